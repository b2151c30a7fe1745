"""Evaluation maps: COLD topological maps in class labels, with the room of every place.

Evaluation needs ground truth for every place, so placeholders (which carry the label of
the room they lie in) are turned into ordinary places: otherwise a model would ignore
their labels (a placeholder is never observed) and they would be neither evidence nor test.

A *data setting* (:data:`DATA_SETTINGS`) says how the raw maps reach the methods: the
thesis' classes without the unknown places, the same with them (a robot's map has them),
and GraphSPN's ten classes on the largest connected component of each map.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topo_spn.data.cold import find_cold_sequences, load_cold_topo_map, parse_rooms
from topo_spn.evaluation.errors import EvaluationError
from topo_spn.graph.categories import CategorySet, load_category_set
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.map_evidence import labels


@dataclass(frozen=True)
class EvalMap:
    """One labelled map: ``truth`` [N] category indices (map order), ``rooms`` [N] room
    index (places of one annotated room share it), ``building`` and ``floor`` for splits."""

    name: str
    building: str
    floor: str
    topo_map: TopoMap
    truth: np.ndarray
    rooms: np.ndarray

    @property
    def categories(self) -> tuple[str, ...]:
        return tuple(self.topo_map.categories)


def as_places(topo_map: TopoMap) -> TopoMap:
    """A copy with every placeholder made an ordinary place (labels and edges kept)."""
    result = TopoMap(topo_map.categories)
    for p in topo_map.places.values():
        result.add_place(Place(p.id, p.x, p.y, False, p.category, p.evidence))
    for a, b, cost in topo_map.edges():
        result.add_edge(a, b, cost)
    return result


def keep_largest_component(topo_map: TopoMap) -> TopoMap:
    """A copy with only the largest connected component (the first of equal size), other
    places dropped with their edges: GraphSPN queries one connected graph per map, and
    dropping unknown places splits some maps into pieces."""
    components = topo_map.connected_components()
    kept = set(max(components, key=len, default=[]))
    result = topo_map.copy()
    for place_id in [p for p in topo_map.places if p not in kept]:
        result.remove_place(place_id)
    return result


def load_cold_eval_maps(
    root: str | Path, category_set: CategorySet, drop_unknown: bool = True, largest_component: bool = False
) -> list[EvalMap]:
    """Every COLD sequence under ``root`` as an :class:`EvalMap` (Stockholm, then Freiburg),
    with ``largest_component`` only the largest connected component of each map (after
    unknown places are dropped)."""
    maps = []
    for files in find_cold_sequences(root):
        topo_map = as_places(category_set.apply(load_cold_topo_map(files), drop_unknown=drop_unknown))
        if largest_component:
            topo_map = keep_largest_component(topo_map)
        room_of = {pid: room for pid, (room, _) in parse_rooms(files.rooms).items()}
        names = [room_of[pid] for pid in topo_map.arrays().ids.tolist()]
        _, rooms = np.unique(np.array(names, dtype=object), return_inverse=True)
        maps.append(
            EvalMap(
                name=files.name,
                building=files.building,
                floor=files.sequence.split("_")[0],
                topo_map=topo_map,
                truth=labels(topo_map, tuple(topo_map.categories)),
                rooms=rooms.astype(np.int64).reshape(-1),
            )
        )
    return maps


class DataSettingError(EvaluationError):
    """An unknown data setting."""


@dataclass(frozen=True)
class DataSetting:
    """How COLD maps become evaluation maps: the category set (by name), whether places of
    its unknown class are dropped with their edges or kept as one more class, and whether
    only each map's largest connected component is kept."""

    name: str
    categories: str
    drop_unknown: bool
    largest_component: bool = False

    def load(self, root: str | Path) -> list[EvalMap]:
        """The COLD maps under ``root`` in this setting."""
        return load_cold_eval_maps(root, load_category_set(self.categories), self.drop_unknown, self.largest_component)


DATA_SETTINGS: dict[str, DataSetting] = {
    s.name: s
    for s in (
        DataSetting("thesis4", "thesis4", drop_unknown=True),  # the thesis' experiments
        DataSetting("thesis4+UN", "thesis4", drop_unknown=False),  # the same with UN places, a fifth class
        DataSetting("cold10", "cold10", drop_unknown=True, largest_component=True),  # GraphSPN's setting
        DataSetting("cold10+UN", "cold10", drop_unknown=False),  # ten classes and UN, the whole map
    )
}
# What ``topo-spn eval`` runs by default: the thesis' classes on whole maps as a robot has
# them, and GraphSPN's setting for comparison with its published numbers.
DEFAULT_DATA_SETTINGS: tuple[str, ...] = ("thesis4+UN", "cold10")


def data_settings(names: Sequence[str]) -> tuple[DataSetting, ...]:
    """The named data settings in order; unknown names are an error that names them all."""
    if not names:
        raise DataSettingError(f"no data setting given; the data settings are {list(DATA_SETTINGS)}")
    if unknown := [n for n in names if n not in DATA_SETTINGS]:
        raise DataSettingError(f"unknown data setting(s) {unknown}; the data settings are {list(DATA_SETTINGS)}")
    return tuple(DATA_SETTINGS[n] for n in names)
