"""The topological-map model: places, placeholders and edges of navigation affordance.

A map is mutated incrementally by the mapper (places and edges added, categories changed)
and read in bulk by the inference code, which wants dense index arrays. So the model keeps
dicts for cheap updates and builds :class:`MapArrays` on demand, cached until the next change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from topo_spn.graph.errors import GraphError
from topo_spn.graph.sorted_keys import unique_keys_inverse


class TopoMapError(GraphError, ValueError):
    """A change would make the map inconsistent (unknown place, bad category, ...)."""


@dataclass
class Place:
    """One place. ``category`` is the observed class (``None`` = unknown);
    ``evidence`` optional per-category likelihoods (soft evidence), one per map category."""

    id: int
    x: float
    y: float
    placeholder: bool = False
    category: str | None = None
    evidence: np.ndarray | None = None


@dataclass(frozen=True)
class MapArrays:
    """Dense view of a map, indexed 0..N-1 in place insertion order.

    ``category_index`` is -1 where unknown; ``evidence`` is [N, C] with rows of ones where a
    place has no soft evidence; ``edges`` holds index pairs (i < j) with ``costs``.
    """

    ids: np.ndarray  # [N] int64
    positions: np.ndarray  # [N, 2] float64
    placeholder: np.ndarray  # [N] bool
    category_index: np.ndarray  # [N] int64
    evidence: np.ndarray  # [N, C] float64
    has_evidence: np.ndarray  # [N] bool
    edges: np.ndarray  # [E, 2] int64
    costs: np.ndarray  # [E] float64

    @property
    def num_places(self) -> int:
        return int(self.ids.shape[0])


@dataclass(eq=False)
class TopoMap:
    """A topological map over a fixed, ordered category set."""

    categories: tuple[str, ...]
    revision: int = 0
    _places: dict[int, Place] = field(default_factory=dict, repr=False)
    _adjacency: dict[int, dict[int, float]] = field(default_factory=dict, repr=False)
    _arrays: MapArrays | None = field(default=None, repr=False, compare=False)
    # a map made by from_arrays builds its dicts on first use (see there)
    _pending: Callable[[], None] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.categories = tuple(self.categories)
        if len(set(self.categories)) != len(self.categories):
            raise TopoMapError(f"duplicate categories in {self.categories}")
        self._category_lookup = {name: i for i, name in enumerate(self.categories)}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TopoMap):
            return NotImplemented
        return (self.categories, self.revision, self.places, self.adjacency) == (other.categories, other.revision, other.places, other.adjacency)

    @property
    def places(self) -> dict[int, Place]:
        """Places by id, in insertion order."""
        self._materialize()
        return self._places

    @property
    def adjacency(self) -> dict[int, dict[int, float]]:
        """Each place's neighbours and edge costs."""
        self._materialize()
        return self._adjacency

    @adjacency.setter
    def adjacency(self, value: dict[int, dict[int, float]]) -> None:
        self._materialize()
        self._adjacency = value

    def _materialize(self) -> None:
        if self._pending is not None:
            build, self._pending = self._pending, None
            build()

    # ------------------------------------------------------------------ queries
    def __len__(self) -> int:
        return self._arrays.num_places if self._pending is not None and self._arrays is not None else len(self.places)

    def __contains__(self, place_id: int) -> bool:
        return place_id in self.places

    def category_index(self, name: str) -> int:
        try:
            return self._category_lookup[name]
        except KeyError:
            raise TopoMapError(f"unknown category {name!r}; the map's categories are {list(self.categories)}") from None

    def neighbors(self, place_id: int) -> list[int]:
        return list(self.adjacency[place_id])

    def degree(self, place_id: int) -> int:
        return len(self.adjacency[place_id])

    def edges(self) -> list[tuple[int, int, float]]:
        """Each undirected edge once, as (smaller id, larger id, cost)."""
        return [(a, b, cost) for a, nbrs in self.adjacency.items() for b, cost in nbrs.items() if a < b]

    @property
    def num_edges(self) -> int:
        return sum(len(n) for n in self.adjacency.values()) // 2

    def connected_components(self) -> list[list[int]]:
        """Place ids per connected component, components in order of their first place."""
        seen: set[int] = set()
        components = []
        for start in self.places:
            if start in seen:
                continue
            stack, component = [start], []
            seen.add(start)
            while stack:
                node = stack.pop()
                component.append(node)
                for nbr in self.adjacency[node]:
                    if nbr not in seen:
                        seen.add(nbr)
                        stack.append(nbr)
            components.append(component)
        return components

    # ------------------------------------------------------------------ updates
    def _changed(self) -> None:
        self._arrays = None
        self.revision += 1

    def add_place(self, place: Place) -> None:
        if place.id in self.places:
            raise TopoMapError(f"place {place.id} already exists")
        self._validate_place(place)
        self.places[place.id] = place
        self.adjacency[place.id] = {}
        self._changed()

    def update_place(self, place: Place) -> None:
        """Replace an existing place (same id), keeping its edges."""
        if place.id not in self.places:
            raise TopoMapError(f"no place {place.id}")
        self._validate_place(place)
        self.places[place.id] = place
        self._changed()

    def remove_place(self, place_id: int) -> None:
        if place_id not in self.places:
            raise TopoMapError(f"no place {place_id}")
        for nbr in self.adjacency.pop(place_id):
            del self.adjacency[nbr][place_id]
        del self.places[place_id]
        self._changed()

    def set_category(self, place_id: int, category: str | None) -> None:
        if place_id not in self.places:
            raise TopoMapError(f"no place {place_id}")
        if category is not None:
            self.category_index(category)
        self.places[place_id].category = category
        self._changed()

    def add_edge(self, a: int, b: int, cost: float | None = None) -> None:
        """Add (or re-cost) the undirected edge a-b; cost defaults to the Euclidean distance."""
        if a == b:
            raise TopoMapError(f"self-loop on place {a}")
        for end in (a, b):
            if end not in self.places:
                raise TopoMapError(f"edge {a}-{b} names unknown place {end}")
        if cost is None:
            pa, pb = self.places[a], self.places[b]
            cost = math.hypot(pa.x - pb.x, pa.y - pb.y)
        if not math.isfinite(cost) or cost < 0:
            raise TopoMapError(f"edge {a}-{b} has invalid cost {cost}")
        self.adjacency[a][b] = float(cost)
        self.adjacency[b][a] = float(cost)
        self._changed()

    def remove_edge(self, a: int, b: int) -> None:
        if b not in self.adjacency.get(a, {}):
            raise TopoMapError(f"no edge {a}-{b}")
        del self.adjacency[a][b]
        del self.adjacency[b][a]
        self._changed()

    def _validate_place(self, place: Place) -> None:
        if not (math.isfinite(place.x) and math.isfinite(place.y)):
            raise TopoMapError(f"place {place.id} has a non-finite position ({place.x}, {place.y})")
        if place.category is not None:
            self.category_index(place.category)
        if place.evidence is not None:
            evidence = np.asarray(place.evidence, dtype=np.float64)
            if evidence.shape != (len(self.categories),):
                raise TopoMapError(
                    f"place {place.id} has {evidence.size} evidence values for {len(self.categories)} categories"
                )
            if not np.all(np.isfinite(evidence)) or np.any(evidence < 0) or not np.any(evidence > 0):
                raise TopoMapError(f"place {place.id} evidence must be finite, >= 0 and not all zero")
            place.evidence = evidence

    # ------------------------------------------------------------------ bulk views
    def arrays(self) -> MapArrays:
        """Dense index arrays of the current map (cached until the next change)."""
        if self._arrays is None:
            self._arrays = self._build_arrays()
        return self._arrays

    def _build_arrays(self) -> MapArrays:
        places = list(self.places.values())
        n, c = len(places), len(self.categories)
        index = {p.id: i for i, p in enumerate(places)}
        evidence = np.ones((n, c))
        has_evidence = np.zeros(n, dtype=bool)
        for i, p in enumerate(places):
            if p.evidence is not None:
                evidence[i] = p.evidence
                has_evidence[i] = True
        edge_list = self.edges()
        edges = np.array([(index[a], index[b]) for a, b, _ in edge_list], dtype=np.int64).reshape(-1, 2)
        edges.sort(axis=1)
        return MapArrays(
            ids=np.array([p.id for p in places], dtype=np.int64),
            positions=np.array([(p.x, p.y) for p in places], dtype=np.float64).reshape(n, 2),
            placeholder=np.array([p.placeholder for p in places], dtype=bool),
            category_index=np.array(
                [-1 if p.category is None else self._category_lookup[p.category] for p in places], dtype=np.int64
            ),
            evidence=evidence,
            has_evidence=has_evidence,
            edges=edges,
            costs=np.array([cost for _, _, cost in edge_list], dtype=np.float64),
        )

    @classmethod
    def from_arrays(
        cls,
        categories: tuple[str, ...],
        arrays: MapArrays,
        edge_ids: np.ndarray,
        revision: int = 0,
    ) -> TopoMap:
        """A map from dense arrays (``arrays.edges`` and ``.costs`` are ignored: ``edge_ids``
        [E, 2] names the ends by place id, ``arrays.costs`` gives their costs), checked as
        :meth:`add_place` and :meth:`add_edge` check one at a time: what a message of
        10,000 places needs without 10,000 interpreter steps of checks. The result's
        :meth:`arrays` are ready (no rebuild); a repeated edge keeps its last cost. Its
        ``places`` and ``adjacency`` dicts are built on first use: inference reads only
        the arrays, and building 10,000 places and 15,000 edges as dicts cost 25 ms.

        Raises :class:`TopoMapError` with the first problem found."""
        topo_map = cls(categories, revision=revision)
        n, c = arrays.ids.shape[0], len(topo_map.categories)
        ids = np.asarray(arrays.ids, dtype=np.int64)
        positions = np.asarray(arrays.positions, dtype=np.float64).reshape(n, 2)
        category_index = np.asarray(arrays.category_index, dtype=np.int64)
        evidence = np.asarray(arrays.evidence, dtype=np.float64).reshape(n, c)
        has_evidence = np.asarray(arrays.has_evidence, dtype=bool)
        order = np.argsort(ids, kind="stable")
        if n and np.any(repeated := ids[order][1:] == ids[order][:-1]):
            raise TopoMapError(f"place {ids[order][1:][repeated][0]} already exists")
        if not np.isfinite(positions).all():
            bad = int(np.nonzero(~np.isfinite(positions).all(axis=1))[0][0])
            raise TopoMapError(f"place {ids[bad]} has a non-finite position ({positions[bad, 0]}, {positions[bad, 1]})")
        if np.any(bad_category := (category_index < -1) | (category_index >= c)):
            raise TopoMapError(f"place {ids[bad_category][0]} has category index {category_index[bad_category][0]} of {c} categories")
        rows = evidence[has_evidence]
        bad_evidence = ~np.isfinite(rows).all(axis=1) | (rows < 0).any(axis=1) | ~(rows > 0).any(axis=1)
        if bad_evidence.any():
            raise TopoMapError(f"place {ids[has_evidence][bad_evidence][0]} evidence must be finite, >= 0 and not all zero")
        edge_ids = np.asarray(edge_ids, dtype=np.int64).reshape(-1, 2)
        costs = np.asarray(arrays.costs, dtype=np.float64)
        position = np.searchsorted(ids[order], edge_ids) if n else np.zeros(edge_ids.shape, dtype=np.int64)
        position = np.minimum(position, max(n - 1, 0))
        known = (ids[order][position] == edge_ids) if n else np.zeros(edge_ids.shape, dtype=bool)
        if not known.all():
            e = int(np.nonzero(~known.all(axis=1))[0][0])
            end = edge_ids[e, 0] if not known[e, 0] else edge_ids[e, 1]
            raise TopoMapError(f"edge {edge_ids[e, 0]}-{edge_ids[e, 1]} names unknown place {end}")
        if np.any(loop := edge_ids[:, 0] == edge_ids[:, 1]):
            raise TopoMapError(f"self-loop on place {edge_ids[loop][0, 0]}")
        if np.any(bad_cost := ~np.isfinite(costs) | (costs < 0)):
            e = int(np.nonzero(bad_cost)[0][0])
            raise TopoMapError(f"edge {edge_ids[e, 0]}-{edge_ids[e, 1]} has invalid cost {costs[e]}")
        index = order[position]  # [E, 2] place indices

        def build_dicts() -> None:  # one interpreter step per place and edge: only when asked
            names = topo_map.categories
            for i in range(n):
                place_id = int(ids[i])
                topo_map._places[place_id] = Place(
                    place_id,
                    float(positions[i, 0]),
                    float(positions[i, 1]),
                    bool(arrays.placeholder[i]),
                    None if category_index[i] < 0 else names[category_index[i]],
                    evidence[i].copy() if has_evidence[i] else None,
                )
                topo_map._adjacency[place_id] = {}
            for (a, b), cost in zip(edge_ids.tolist(), costs.tolist()):
                topo_map._adjacency[a][b] = cost
                topo_map._adjacency[b][a] = cost

        topo_map._pending = build_dicts
        # the arrays as _build_arrays orders them: edges by their smaller id's place, then
        # in the order that place's edges were first added; each with its last cost
        low = np.where(edge_ids[:, 0] < edge_ids[:, 1], index[:, 0], index[:, 1])
        keys = np.minimum(index[:, 0], index[:, 1]) * (n + 1) + np.maximum(index[:, 0], index[:, 1])
        _, first, inverse = unique_keys_inverse(keys)
        last = np.zeros(first.size, dtype=np.int64)
        np.maximum.at(last, inverse.ravel(), np.arange(keys.size))  # each edge's last occurrence
        order = np.lexsort((first, low[first]))
        first, last = first[order], last[order]
        ends = index[first]
        pairs = np.stack([np.minimum(ends[:, 0], ends[:, 1]), np.maximum(ends[:, 0], ends[:, 1])], axis=1)  # np.sort(axis=1): 8x slower
        topo_map._arrays = MapArrays(
            ids=ids.copy(),
            positions=positions.copy(),
            placeholder=np.asarray(arrays.placeholder, dtype=bool).copy(),
            category_index=category_index.copy(),
            evidence=np.where(has_evidence[:, None], evidence, 1.0),
            has_evidence=has_evidence.copy(),
            edges=pairs.astype(np.int64).reshape(-1, 2),
            costs=costs[last].copy(),
        )
        return topo_map

    def copy(self) -> TopoMap:
        clone = TopoMap(self.categories, revision=self.revision)
        for p in self.places.values():
            clone.places[p.id] = Place(
                p.id, p.x, p.y, p.placeholder, p.category, None if p.evidence is None else p.evidence.copy()
            )
        clone.adjacency = {a: dict(n) for a, n in self.adjacency.items()}
        return clone


def maps_close(a: TopoMap, b: TopoMap, atol: float = 1e-5) -> bool:
    """Same categories, places (ids in order, flags, categories) and edges, with positions,
    evidence and costs equal to ``atol`` (messages carry float32, the model float64)."""
    if a.categories != b.categories or list(a.places) != list(b.places):
        return False
    for pa, pb in zip(a.places.values(), b.places.values()):
        if (pa.placeholder, pa.category) != (pb.placeholder, pb.category):
            return False
        if abs(pa.x - pb.x) > atol or abs(pa.y - pb.y) > atol:
            return False
        if (pa.evidence is None) != (pb.evidence is None):
            return False
        if pa.evidence is not None and not np.allclose(pa.evidence, pb.evidence, atol=atol, rtol=0):
            return False
    edges_a, edges_b = a.edges(), b.edges()
    if sorted((x, y) for x, y, _ in edges_a) != sorted((x, y) for x, y, _ in edges_b):
        return False
    costs_b = {(x, y): c for x, y, c in edges_b}
    return all(abs(c - costs_b[(x, y)]) <= atol for x, y, c in edges_a)


def disjoint_union(maps: list[TopoMap], spacing: float = 50.0) -> TopoMap:
    """One map holding copies of ``maps`` side by side (map k shifted by k·``spacing`` in x),
    ids renumbered 0..N-1: a big map with many components, for scaling benchmarks and tests."""
    if not maps:
        raise TopoMapError("disjoint_union needs at least one map")
    union = TopoMap(maps[0].categories)
    next_id = 0
    for k, topo_map in enumerate(maps):
        if topo_map.categories != union.categories:
            raise TopoMapError("disjoint_union needs maps over the same categories")
        new_ids = {}
        for p in topo_map.places.values():
            new_ids[p.id] = next_id
            evidence = None if p.evidence is None else p.evidence.copy()
            union.places[next_id] = Place(next_id, p.x + k * spacing, p.y, p.placeholder, p.category, evidence)
            union.adjacency[next_id] = {}
            next_id += 1
        for a, b, cost in topo_map.edges():
            union.adjacency[new_ids[a]][new_ids[b]] = cost
            union.adjacency[new_ids[b]][new_ids[a]] = cost
    union._changed()
    return union
