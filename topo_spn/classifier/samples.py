"""Training samples: the labelled places of recorded sequences, as scans.

A sample is a visited place (not a placeholder: those the robot never stood at) with a
category, its raw label mapped by a category set. The unknown class is kept by default: a
robot meets kitchens, stairs and printer rooms too, and the classifier must be able to say
"none of the named classes" rather than force one of them.

Each sample carries the floor it comes from (``groups``): the sequences of one COLD floor
share the floor plan and nearly the same places, so held-out data must be whole floors.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from topo_spn.classifier.errors import ClassifierError
from topo_spn.classifier.scan import Scan, ScanConfig, cast_scans
from topo_spn.data.grid import OccupancyGrid
from topo_spn.data.sequence import Sequence
from topo_spn.graph.categories import CategorySet


class SampleError(ClassifierError):
    """Samples that cannot be used: empty, mismatched or without a class."""


@dataclass(frozen=True)
class PlaceSamples:
    """``scans`` of N places, ``labels`` [N] (indices into ``categories``), ``groups`` [N]
    (floor index: samples of one floor share a value)."""

    scans: Scan
    labels: np.ndarray
    groups: np.ndarray
    categories: tuple[str, ...]

    def __post_init__(self) -> None:
        n = len(self.labels)
        if self.scans.num_scans != n or self.groups.shape != (n,):
            raise SampleError(f"samples disagree: {self.scans.num_scans} scans, labels {self.labels.shape}, "
                              f"groups {self.groups.shape}")
        if n and (self.labels.min() < 0 or self.labels.max() >= len(self.categories)):
            raise SampleError(f"labels must index the {len(self.categories)} categories")

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, keep: np.ndarray) -> PlaceSamples:
        """The samples selected by a boolean mask or index array."""
        return PlaceSamples(self.scans.subset(keep), self.labels[keep], self.groups[keep], self.categories)

    def class_counts(self) -> np.ndarray:
        return np.bincount(self.labels, minlength=len(self.categories))

    @staticmethod
    def concatenate(parts: Iterable[PlaceSamples]) -> PlaceSamples:
        """One sample set of several with the same categories; each part's floors stay
        floors of their own (groups renumbered after the previous parts')."""
        parts = list(parts)
        if not parts or len({p.categories for p in parts}) != 1:
            raise SampleError("concatenate needs at least one sample set, all with the same categories")
        offsets = np.cumsum([0] + [int(p.groups.max(initial=-1)) + 1 for p in parts[:-1]])
        return PlaceSamples(
            Scan.concatenate([p.scans for p in parts]),
            np.concatenate([p.labels for p in parts]),
            np.concatenate([p.groups + offset for p, offset in zip(parts, offsets)]),
            parts[0].categories,
        )


def labelled_places(
    sequence: Sequence, category_set: CategorySet, drop_unknown: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Positions [N, 2] and class indices [N] (into ``category_set.categories(drop_unknown)``)
    of the sequence's visited places that have a category."""
    categories = category_set.categories(drop_unknown)
    places = [p for p in sequence.topo_map.places.values() if not p.placeholder and p.category is not None]
    classes = category_set.classify_all(p.category for p in places)
    keep = [i for i, c in enumerate(classes) if c in categories]
    positions = np.array([(places[i].x, places[i].y) for i in keep], dtype=np.float64).reshape(-1, 2)
    labels = np.array([categories.index(classes[i]) for i in keep], dtype=np.int64)
    return positions, labels


def place_samples(
    sequences: Iterable[Sequence],
    category_set: CategorySet,
    scan_config: ScanConfig | None = None,
    drop_unknown: bool = False,
) -> PlaceSamples:
    """Scans of the labelled visited places of ``sequences``, cast on each sequence's grid;
    sequences with the same grid content are one floor (group)."""
    floors: dict[bytes, int] = {}
    scans, labels, groups = [], [], []
    for sequence in sequences:
        positions, classes = labelled_places(sequence, category_set, drop_unknown)
        scans.append(cast_scans(sequence.grid, positions, scan_config))
        labels.append(classes)
        groups.append(np.full(len(classes), floors.setdefault(_grid_key(sequence.grid), len(floors))))
    if not sum(map(len, labels)):
        raise SampleError("no labelled visited places in the sequences")
    return PlaceSamples(
        Scan.concatenate(scans), np.concatenate(labels), np.concatenate(groups), category_set.categories(drop_unknown)
    )


def _grid_key(grid: OccupancyGrid) -> bytes:
    """Identifies a grid by content (sequences loaded without a shared grid cache get equal,
    not identical, grids)."""
    digest = hashlib.blake2b(grid.data.tobytes(), digest_size=16)
    digest.update(np.array([grid.resolution, grid.origin_x, grid.origin_y, *grid.data.shape]).tobytes())
    return digest.digest()
