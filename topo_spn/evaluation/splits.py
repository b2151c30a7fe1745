"""Train/test splits of evaluation maps: every test map is one the model never saw.

* ``cross-building``: train on Stockholm, test on Freiburg, and the other way round;
* ``floors``: Stockholm only, train on three floors and test on the fourth (4 folds, the
  thesis' place-grid protocol). Sequences of one floor are near-duplicates of one another,
  so folds split by floor, never by sequence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from topo_spn.evaluation.data import EvalMap
from topo_spn.evaluation.errors import EvaluationError

SPLIT_GROUPS = ("cross-building", "floors")


class SplitError(EvaluationError):
    """A split group is unknown or a fold would have no train or no test maps."""


@dataclass(frozen=True)
class Split:
    name: str
    train: tuple[EvalMap, ...]
    test: tuple[EvalMap, ...]


def _split(name: str, train: list[EvalMap], test: list[EvalMap]) -> Split:
    if not train or not test:
        raise SplitError(f"split {name!r} has {len(train)} train and {len(test)} test maps")
    return Split(name, tuple(train), tuple(test))


def make_splits(group: str, maps: Sequence[EvalMap]) -> list[Split]:
    """The folds of a split group (see the module docstring)."""
    if group == "cross-building":
        buildings = sorted({m.building for m in maps})
        if len(buildings) < 2:
            raise SplitError(f"cross-building needs two buildings, found {buildings}")
        return [
            _split(f"{a}->{b}", [m for m in maps if m.building == a], [m for m in maps if m.building == b])
            for a in buildings
            for b in buildings
            if a != b
        ]
    if group == "floors":
        stockholm = [m for m in maps if m.building == "Stockholm"]
        floors = sorted({m.floor for m in stockholm})
        return [
            _split(f"Stockholm {f} held out", [m for m in stockholm if m.floor != f], [m for m in stockholm if m.floor == f])
            for f in floors
        ]
    raise SplitError(f"unknown split group {group!r}; the groups are {list(SPLIT_GROUPS)}")
