"""The base of :mod:`topo_spn.data`'s errors."""

from topo_spn.errors import TopoSpnError


class DataError(TopoSpnError):
    """A bag, COLD file, occupancy grid or the message definitions cannot be used; lets a
    caller that reads data catch one type for every reader."""
