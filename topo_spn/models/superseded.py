"""Abandoning inference on a map that a newer one has already replaced.

A robot's mapper can publish faster than a large or freshly re-wired map is answered; a
node that finishes every map it started answers the newest one only after all the work on
the ones in between (issue: a good map sent after a 1,500-place star waited 17.7 s). So
inference takes an optional ``should_stop`` check, asked between its steps (after the
partitioning, after the instance SPN, before every BP update): when it says a newer map is
waiting, :class:`Superseded` ends the work, and the node starts on the newer map. A check
costs a lock-free read, so a step of a few milliseconds is the latency it adds.
"""

from __future__ import annotations

from collections.abc import Callable

StopCheck = Callable[[], bool]
"""Says whether the work in progress is no longer wanted (a newer map is waiting)."""


class Superseded(Exception):
    """Inference stopped because its ``should_stop`` check asked it to. Not a
    :class:`~topo_spn.errors.TopoSpnError`: nothing is wrong with the input."""


def stop_if_asked(should_stop: StopCheck | None) -> None:
    """Raise :class:`Superseded` if ``should_stop`` (optional) says so."""
    if should_stop is not None and should_stop():
        raise Superseded("a newer map is waiting")
