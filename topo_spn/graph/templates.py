"""Templates of the template-based method (thesis §4.3): small graph structures that tile a map.

A template has a fixed number of *slots* (its places, in a fixed order that its SPN sees as
variables 0..size-1) and a ``match_graph`` that, given pivots, returns the places of one
occurrence around each pivot among the places still available. Slots a match cannot fill
(a star with fewer than four free neighbours) hold :data:`PAD`; the SPN marginalises them.

``match_graph`` is vectorised: Algorithm 1 runs all pivots of all K partitions of a map
at once (see :mod:`topo_spn.graph.partition`), so one call takes arrays of (partition,
pivot) pairs and the availability of every place in every partition. Python loops here
would cost O(places x partitions) interpreter steps, which a 10,000-place map cannot afford.

Symmetric templates (a pair read backwards is still a pair) list their slot permutations
in ``symmetries``; training adds the mirrored orders of each occurrence so the SPN does not
learn an order the matcher picked at random. ``order_score`` ranks orders where the
template *does* prefer one (a pair of three-node paths reads best with the two linked ends
next to each other): only orders of maximal score are mirrors.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from topo_spn.graph.errors import GraphError

PAD = -1  # an empty slot (and an absent neighbour in PlaceGraph.neighbors)


class TemplateError(GraphError, ValueError):
    """An unknown template name or an invalid template list."""


# ---------------------------------------------------------------------- the graph they match on
@dataclass(frozen=True, eq=False)
class PlaceGraph:
    """Structure of a map as arrays, for matching: places 0..N-1 and their neighbours.

    ``neighbors`` is [N, D] (D = the largest degree), padded with :data:`PAD`. A row may
    list a neighbour twice (the graph of three-node paths does: two paths linked by two
    edges); matching then simply favours the better-linked neighbour.
    """

    num_places: int
    neighbors: np.ndarray = field(repr=False)

    @classmethod
    def from_edges(cls, num_places: int, edges: np.ndarray) -> PlaceGraph:
        """The graph of ``edges`` ([E, 2] index pairs; duplicates and order do not matter)."""
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if edges.size and (edges.min() < 0 or edges.max() >= num_places):
            raise TemplateError(f"edge index out of range for {num_places} places")
        if np.any(edges[:, 0] == edges[:, 1]):
            raise TemplateError("self-loops are not edges of a place graph")
        low, high = edges.min(axis=1), edges.max(axis=1)
        unique = np.unique(low * num_places + high)  # 1-D keys: much faster than unique rows
        edges = np.stack([unique // num_places, unique % num_places], axis=1)
        return cls(num_places, _padded_neighbors(num_places, np.concatenate([edges, edges[:, ::-1]])))

    @cached_property
    def edges(self) -> np.ndarray:
        """[E, 2] each undirected edge once, as (a, b) with a < b, sorted."""
        src = np.broadcast_to(np.arange(self.num_places)[:, None], self.neighbors.shape)
        keep = src < self.neighbors
        keys = np.unique(src[keep] * self.num_places + self.neighbors[keep])
        return np.stack([keys // self.num_places, keys % self.num_places], axis=1).reshape(-1, 2)

    def components(self) -> np.ndarray:
        """[N] connected-component label of every place (0..number of components - 1)."""
        edges = self.edges
        adjacency = scipy.sparse.coo_matrix(
            (np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(self.num_places, self.num_places)
        )
        return scipy.sparse.csgraph.connected_components(adjacency, directed=False)[1].astype(np.int64)

    def has_edge(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Elementwise over 1-D arrays: is there an edge a-b? (False where either is PAD.)"""
        a, b = np.asarray(a), np.asarray(b)
        rows = self.neighbors[np.where(a >= 0, a, 0)]
        return (a >= 0) & (b >= 0) & np.any(rows == b[:, None], axis=1)


def _padded_neighbors(num_places: int, directed: np.ndarray) -> np.ndarray:
    """[N, max degree] neighbour lists from directed edges, padded with PAD."""
    if directed.size == 0:
        return np.full((num_places, 0), PAD, dtype=np.int64)
    order = np.lexsort((directed[:, 1], directed[:, 0]))
    src, dst = directed[order, 0], directed[order, 1]
    degree = np.bincount(src, minlength=num_places)
    starts = np.concatenate([[0], np.cumsum(degree)[:-1]])
    rank = np.arange(src.size) - starts[src]
    table = np.full((num_places, int(degree.max())), PAD, dtype=np.int64)
    table[src, rank] = dst
    return table


def pick_available_neighbors(
    graph: PlaceGraph,
    part: np.ndarray,
    centre: np.ndarray,
    available: np.ndarray,
    rng: np.random.Generator,
    count: int,
    exclude: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``count`` distinct random available neighbours of each centre.

    Returns ([P, count] places, PAD where there were fewer, [P] how many were found).
    ``available`` is [K, N]; ``part`` says which partition's availability each row uses.
    """
    cand = graph.neighbors[centre]  # [P, D]
    ok = cand >= 0
    flat = available.reshape(-1)  # one flat gather is much cheaper than 2-D fancy indexing
    ok &= flat[(part * available.shape[1])[:, None] + np.where(ok, cand, 0)]
    if exclude is not None:
        ok &= cand != exclude[:, None]
    if cand.shape[1] < count:  # fewer neighbour columns than wanted: pad
        extra = count - cand.shape[1]
        cand = np.pad(cand, ((0, 0), (0, extra)), constant_values=PAD)
        ok = np.pad(ok, ((0, 0), (0, extra)), constant_values=False)
    key = np.where(ok, rng.random(cand.shape, dtype=np.float32), np.float32(-1.0))
    base = np.arange(cand.shape[0]) * cand.shape[1]
    flat_key, flat_cand = key.reshape(-1), cand.reshape(-1)
    chosen = np.full((cand.shape[0], count), PAD, dtype=np.int64)
    found = np.zeros(cand.shape[0], dtype=np.int64)
    for slot in range(count):  # count <= 4: repeated argmax beats a full argsort
        at = base + np.argmax(key, axis=1)  # flat indices: cheaper than 2-D fancy indexing
        hit = flat_key[at] >= 0
        chosen[:, slot] = np.where(hit, flat_cand[at], PAD)
        found += hit
        flat_key[at] = -1.0
    return chosen, found


# ---------------------------------------------------------------------- templates
class Template(ABC):
    """A basic structure: ``size`` ordered slots and a matcher (thesis Algorithm 1's match_graph)."""

    name: str
    size: int

    @abstractmethod
    def match_graph(
        self, graph: PlaceGraph, part: np.ndarray, pivot: np.ndarray, available: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Occurrences at each (partition, pivot) among available places.

        Returns ([P, size] places with PAD in empty slots, [P] bool: a match was found).
        Every returned place is available and the pivot is one of them.
        """

    @property
    def symmetries(self) -> np.ndarray:
        """[S, size] slot permutations mapping an occurrence to an equally valid one."""
        return np.arange(self.size)[None, :]

    def order_score(self, graph: PlaceGraph, places: np.ndarray) -> np.ndarray:
        """[P] preference of each order (higher is better); by default all orders are equal."""
        return np.zeros(places.shape[0], dtype=np.int64)

    def mirrored_orders(self, graph: PlaceGraph, places: np.ndarray) -> np.ndarray:
        """[P, S, size]: every distinct symmetric order of each occurrence; orders that score
        below the best, and repeats (a star's empty slots swapped), are marked by a first
        slot of PAD (callers drop them)."""
        variants, scores = self._scored_orders(graph, places)
        keep = scores == scores.max(axis=1, keepdims=True)
        same = np.all(variants[:, :, None, :] == variants[:, None, :, :], axis=-1)  # [P, S, S]
        keep &= ~np.any(np.tril(same, k=-1), axis=2)  # drop orders equal to an earlier one
        variants[~keep, 0] = PAD
        return variants

    def best_order(self, graph: PlaceGraph, places: np.ndarray) -> np.ndarray:
        """[P, size] each occurrence in its first order of maximal score (how it is stored)."""
        variants, scores = self._scored_orders(graph, places)
        return variants[np.arange(places.shape[0]), scores.argmax(axis=1)]

    def _scored_orders(self, graph: PlaceGraph, places: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every symmetric order of each occurrence [P, S, size] and its score [P, S]."""
        variants = places[:, self.symmetries]
        scores = np.stack([self.order_score(graph, variants[:, s]) for s in range(variants.shape[1])], axis=1)
        return variants, scores

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Singleton(Template):
    """One place: the fall-back that lets every partition cover every place."""

    name, size = "singleton", 1

    def match_graph(self, graph, part, pivot, available, rng):
        return pivot[:, None].copy(), available[part, pivot]


class Isolated(Template):
    """A place without neighbours. It is a structure of its own, not a leftover: after
    unknown-class places are dropped (the thesis' setting), isolated places are mostly
    doorways into dropped rooms, which a leftover singleton's distribution cannot say."""

    name, size = "isolated", 1

    def match_graph(self, graph, part, pivot, available, rng):
        return pivot[:, None].copy(), available[part, pivot] & np.all(graph.neighbors[pivot] < 0, axis=1)


class Pair(Template):
    """Two adjacent places (pivot, neighbour); reading it backwards is the same pair."""

    name, size = "pair", 2

    def match_graph(self, graph, part, pivot, available, rng):
        nbr, found = pick_available_neighbors(graph, part, pivot, available, rng, 1)
        return np.stack([pivot, nbr[:, 0]], axis=1), found >= 1

    @property
    def symmetries(self) -> np.ndarray:
        return np.array([[0, 1], [1, 0]])


class ThreePath(Template):
    """A path A-P-B of three places, P in the middle slot.

    The pivot is tried as the centre first (two free neighbours), else as an end (a free
    neighbour that has another free neighbour), which covers more places than centres alone.
    """

    name, size = "three", 3

    def match_graph(self, graph, part, pivot, available, rng):
        ends, found = pick_available_neighbors(graph, part, pivot, available, rng, 2)
        as_centre = np.stack([ends[:, 0], pivot, ends[:, 1]], axis=1)
        use_centre = found >= 2
        places, ok = as_centre, use_centre.copy()
        end = np.nonzero(found == 1)[0]  # one free neighbour: try the pivot as an end
        far, far_found = pick_available_neighbors(graph, part[end], ends[end, 0], available, rng, 1, exclude=pivot[end])
        places[end] = np.stack([pivot[end], ends[end, 0], far[:, 0]], axis=1)
        ok[end] = far_found >= 1
        return places, ok

    @property
    def symmetries(self) -> np.ndarray:
        return np.array([[0, 1, 2], [2, 1, 0]])


@dataclass(frozen=True, repr=False)
class Star(Template):
    """A centre (slot 0) and between ``min_arms`` and ``max_arms`` of its neighbours.

    Arms fill the first slots; missing arms are PAD, so a star of degree-2 places is the
    same template as a star of degree-4 places with two slots marginalised.
    """

    max_arms: int = 4
    min_arms: int = 2

    def __post_init__(self) -> None:
        if not 1 <= self.min_arms <= self.max_arms:
            raise TemplateError(f"star needs 1 <= min_arms <= max_arms, got {self.min_arms}, {self.max_arms}")

    @property
    def name(self) -> str:  # type: ignore[override]
        return "star"

    @property
    def size(self) -> int:  # type: ignore[override]
        return 1 + self.max_arms

    def match_graph(self, graph, part, pivot, available, rng):
        arms, found = pick_available_neighbors(graph, part, pivot, available, rng, self.max_arms)
        return np.concatenate([pivot[:, None], arms], axis=1), found >= self.min_arms

    @property
    def symmetries(self) -> np.ndarray:
        return np.array([(0, *p) for p in itertools.permutations(range(1, self.size))])

    def order_score(self, graph, places):
        """Orders with every filled arm before every empty slot score 0, the others -1."""
        arms = places[:, 1:] >= 0
        return np.where(np.all(arms[:, :-1] >= arms[:, 1:], axis=1), 0, -1)


LINK = 100  # a link between the halves outranks any order the halves prefer


@dataclass(frozen=True, repr=False)
class LinkedPair(Template):
    """The thesis' template hierarchy: two occurrences of ``inner`` linked by an edge.

    Matched in two levels (Algorithm 1 on the map with ``inner``, then on the graph of those
    occurrences with :class:`Pair`), so :meth:`match_graph` is the outer level's: it works on
    the supergraph whose nodes are inner occurrences. Slots are the first occurrence's, then
    the second's; orders that put a linked pair of ends in the middle slots are preferred,
    then orders each half prefers. Nesting gives bigger templates: the pair of three-node
    paths (6 places, the thesis' hierarchy) and the pair of those (12 places), which sees a
    whole small room at once.
    """

    inner: Template
    name: str
    outer: Template = field(default_factory=Pair)

    @property
    def size(self) -> int:  # type: ignore[override]
        return 2 * self.inner.size

    def match_graph(self, graph, part, pivot, available, rng):
        return self.outer.match_graph(graph, part, pivot, available, rng)

    @cached_property
    def symmetries(self) -> np.ndarray:  # type: ignore[override]
        half = self.inner.size
        orders = []
        for a, b in itertools.product(self.inner.symmetries, repeat=2):
            first, second = list(a), [half + i for i in b]
            orders += [first + second, second + first]
        return np.array(orders)

    def order_score(self, graph, places):
        """``LINK`` x (2 for an edge between the middle slots, 1 each for the edges from one
        middle slot to the other half's second slot), plus each half's own order score."""
        h, e = self.inner.size, graph.has_edge
        link = 2 * e(places[:, h - 1], places[:, h]).astype(np.int64) + e(places[:, h - 1], places[:, h + 1])
        link += e(places[:, h - 2], places[:, h])
        halves = self.inner.order_score(graph, places[:, :h]) + self.inner.order_score(graph, places[:, h:])
        return LINK * link + halves

    def __repr__(self) -> str:
        return f"LinkedPair({self.inner!r}, {self.name!r})"


def pair_of_threes() -> LinkedPair:
    return LinkedPair(ThreePath(), "pair_of_threes")


def pair_of_pairs() -> LinkedPair:
    return LinkedPair(pair_of_threes(), "pair_of_pairs")


TEMPLATES: dict[str, Callable[[], Template]] = {
    "singleton": Singleton,
    "isolated": Isolated,
    "pair": Pair,
    "three": ThreePath,
    "star": Star,
    "pair_of_threes": pair_of_threes,
    "pair_of_pairs": pair_of_pairs,
}


def template_by_name(name: str) -> Template:
    try:
        return TEMPLATES[name]()
    except KeyError:
        raise TemplateError(f"unknown template {name!r}; the templates are {sorted(TEMPLATES)}") from None


def template_list(names: list[str] | tuple[str, ...]) -> tuple[Template, ...]:
    """Templates in partitioning order (largest first); the last must be the singleton, so
    that leftovers are always covered and every partition covers every place exactly once."""
    templates = tuple(template_by_name(n) for n in names)
    if not templates or templates[-1].name != "singleton":
        raise TemplateError(f"the template list must end with 'singleton', got {list(names)}")
    if len({t.name for t in templates}) != len(templates):
        raise TemplateError(f"duplicate templates in {list(names)}")
    return templates
