"""The base of :mod:`topo_spn.classifier`'s errors, in a module of its own because
:mod:`.model`, which raises it, imports :mod:`.scan` and :mod:`.samples`, whose errors
derive from it."""

from topo_spn.errors import TopoSpnError


class ClassifierError(TopoSpnError, ValueError):
    """Bad classifier settings, or input the classifier cannot score; also the base of the
    classifier's other errors (scans, samples, files), so a caller catches one type."""
