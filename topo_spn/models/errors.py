"""The base of :mod:`topo_spn.models`' errors."""

from topo_spn.errors import TopoSpnError


class ModelError(TopoSpnError):
    """Settings, training data, a query or a model file that a model cannot use; lets a
    caller catch one type for every method."""
