"""The one base class of the package's errors.

A command reads files, messages and settings written by someone else; when one of them
cannot be used it should print what is wrong and exit non-zero, not show a traceback. With
one base, a command catches :class:`TopoSpnError` instead of a tuple of a dozen types that
goes stale whenever a module gains an error. Each subpackage with several errors derives its
own base from it (:class:`topo_spn.data.errors.DataError`, ...), so a caller can also catch
one layer's errors.
"""


class TopoSpnError(Exception):
    """Base of every error this package raises on bad input: a file, message, settings file
    or data set it cannot use, or a broken install (missing packaged files). The message says
    what is wrong and names the source, so printing it is enough.

    Subclasses keep a builtin second base (``ValueError``, ``RuntimeError``,
    ``FileNotFoundError``) so that code catching those keeps working. Errors that signal a bug
    rather than bad input (:class:`topo_spn.graph.partition.PartitionError`) deliberately do
    not derive from it: a command must not report a bug as if the user's input were wrong.
    """
