"""The base of :mod:`topo_spn.graph`'s input errors."""

from topo_spn.errors import TopoSpnError


class GraphError(TopoSpnError):
    """A category set, template list or map change cannot be used; lets a caller catch one
    type for the map model. :class:`topo_spn.graph.partition.PartitionError` is not one: it
    signals a bug, not bad input."""
