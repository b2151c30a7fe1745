"""The base of :mod:`topo_spn.evaluation`'s errors, in a module of its own because
:mod:`.runner`, which raises it, imports :mod:`.data` and :mod:`.splits`, whose errors
derive from it."""

from topo_spn.errors import TopoSpnError


class EvaluationError(TopoSpnError, ValueError):
    """An unknown protocol or unusable settings; also the base of the evaluation's other
    errors (data settings, splits), so a caller catches one type."""
