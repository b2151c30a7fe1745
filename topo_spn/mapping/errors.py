"""The base of :mod:`topo_spn.mapping`'s errors."""

from topo_spn.errors import TopoSpnError


class MappingError(TopoSpnError):
    """An input, classifier or snapshot that the mapper cannot use; lets a caller (the
    mapper node) catch one type for the mapper."""
