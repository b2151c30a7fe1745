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
from topo_spn.graph.sorted_keys import unique_keys

PAD = -1  # an empty slot (and an absent neighbour in PlaceGraph.neighbors)


class TemplateError(GraphError, ValueError):
    """An unknown template name or an invalid template list."""


# ---------------------------------------------------------------------- the graph they match on
TABLE_DEGREE = 16
"""The neighbour table has at most max(TABLE_DEGREE, twice the mean degree) columns; places
with more neighbours (hubs) keep their complete lists in :class:`HubLists`."""


@dataclass(frozen=True, eq=False)
class HubLists:
    """Complete neighbour lists of the places whose table row is truncated (the *hubs*), as
    CSR: ``neighbors[start[i]:start[i + 1]]`` are the neighbours of place ``places[i]``,
    ascending. ``edge_keys`` [E] are ``a * N + b`` (a < b) of every edge, sorted, for exact
    edge look-ups. All O(N + E)."""

    places: np.ndarray
    start: np.ndarray
    neighbors: np.ndarray
    edge_keys: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(self.places.nbytes + self.start.nbytes + self.neighbors.nbytes + self.edge_keys.nbytes)


@dataclass(frozen=True, eq=False)
class PlaceGraph:
    """Structure of a map as arrays, for matching: places 0..N-1 and their neighbours.

    ``neighbors`` is [N, D], padded with :data:`PAD`. A row may list a neighbour twice (the
    graph of three-node paths does: two paths linked by two edges); matching then simply
    favours the better-linked neighbour.

    Memory is O(N + E) whatever the degrees (issue #15: one hub joined to every place used
    to make the table N x N). :meth:`from_edges` makes D the largest degree, but at most
    max(:data:`TABLE_DEGREE`, twice the mean degree rounded up), so N x D is at most
    max(16 N, 4 E + 2 N). A place of more than D neighbours (a *hub*) lists its D
    lowest-numbered neighbours in its row and all of them in ``hubs`` (:class:`HubLists`,
    None when no place is a hub: then the table is complete and everything is as it was).
    Every other row is complete, so a hub is listed in the row of each neighbour that is
    not a hub itself.

    Exact for hubs: :func:`pick_available_neighbors` (so every template's matcher) draws a
    hub's neighbours from its complete list, uniformly among the available ones, and
    :attr:`edges`, :meth:`has_edge` (the hierarchy's order scores) and :meth:`components`
    use every edge. Only code that reads the table directly sees a hub's first D
    neighbours alone, because gathering complete rows would make every pivot's gather as
    wide as the hub (the N x N of issue #15). In :mod:`topo_spn.graph.partition` that is
    (1) the count of free neighbours behind Algorithm 1's critical-place priority (a hub's
    count covers its first D, and drops when any neighbour is taken): priorities only; (2)
    the links of the hierarchy's graph of inner occurrences: an occurrence holding a hub
    lists links to the occurrences of its first D neighbours only, but each of those others
    lists its link to the hub's occurrence, so a pair can still form from that side; a link
    is lost only where every edge between the two occurrences joins two hubs neither of
    whose rows lists the other. In :mod:`topo_spn.graph.partition_update`, (3) the region
    re-partitioned around a changed hub grows only by its first D neighbours: fewer
    occurrences are dissolved, none invalid (a kept occurrence holds no changed place).
    Occurrences stay connected by real edges, matched to their template, and exact covers.
    """

    num_places: int
    neighbors: np.ndarray = field(repr=False)
    hubs: HubLists | None = field(default=None, repr=False)

    @classmethod
    def from_edges(cls, num_places: int, edges: np.ndarray) -> PlaceGraph:
        """The graph of ``edges`` ([E, 2] index pairs; duplicates and order do not matter)."""
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if edges.size and (edges.min() < 0 or edges.max() >= num_places):
            raise TemplateError(f"edge index out of range for {num_places} places")
        if np.any(edges[:, 0] == edges[:, 1]):
            raise TemplateError("self-loops are not edges of a place graph")
        low, high = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
        unique = unique_keys(low * num_places + high)  # 1-D keys: much faster than unique rows
        edges = np.stack([unique // num_places, unique % num_places], axis=1)
        table, hubs = _neighbor_table(num_places, np.concatenate([edges, edges[:, ::-1]]), unique)
        return cls(num_places, table, hubs)

    @property
    def nbytes(self) -> int:
        """Bytes of the graph's arrays (the table and any hub lists)."""
        return int(self.neighbors.nbytes + (self.hubs.nbytes if self.hubs is not None else 0))

    @cached_property
    def edges(self) -> np.ndarray:
        """[E, 2] each undirected edge once, as (a, b) with a < b, sorted."""
        if self.hubs is not None:
            keys = self.hubs.edge_keys
            return np.stack([keys // self.num_places, keys % self.num_places], axis=1).reshape(-1, 2)
        src = np.broadcast_to(np.arange(self.num_places)[:, None], self.neighbors.shape)
        keep = src < self.neighbors
        keys = unique_keys(src[keep] * self.num_places + self.neighbors[keep])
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
        if self.hubs is not None:  # a hub's row is truncated: look the edge up among all
            keys = self.hubs.edge_keys
            key = np.minimum(a, b) * self.num_places + np.maximum(a, b)
            at = np.minimum(np.searchsorted(keys, key), keys.size - 1)
            return (a >= 0) & (b >= 0) & (keys[at] == key)
        rows = self.neighbors[np.where(a >= 0, a, 0)]
        return (a >= 0) & (b >= 0) & np.any(rows == b[:, None], axis=1)

    def hub_index(self, places: np.ndarray) -> np.ndarray:
        """[P] each place's index in ``hubs.places``, -1 where its table row is complete."""
        if self.hubs is None:
            return np.full(np.shape(places), -1, dtype=np.int64)
        hubs = self.hubs.places
        at = np.minimum(np.searchsorted(hubs, places), hubs.size - 1)
        return np.where(hubs[at] == places, at, -1)


def table_width(num_places: int, num_directed: int) -> int:
    """Most columns of a neighbour table: max(:data:`TABLE_DEGREE`, 2 x the mean degree, rounded up)."""
    return max(TABLE_DEGREE, 2 * -(-num_directed // max(num_places, 1)))


def _neighbor_table(num_places: int, directed: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, HubLists | None]:
    """[N, D] neighbour lists from directed edges, ascending, padded with PAD (D: the largest
    degree, at most :func:`table_width`), and the complete lists of the places they truncate.
    ``keys`` are the sorted undirected edge keys (kept for exact look-ups when there are hubs)."""
    if directed.size == 0:
        return np.full((num_places, 0), PAD, dtype=np.int64), None
    ordered = np.sort(directed[:, 0] * num_places + directed[:, 1])  # one int64 sort: 8x faster than a lexsort
    src, dst = ordered // num_places, ordered % num_places
    degree = np.bincount(src, minlength=num_places)
    starts = np.concatenate([[0], np.cumsum(degree)[:-1]])
    rank = np.arange(src.size) - starts[src]
    largest = int(degree.max())
    width = min(largest, table_width(num_places, src.size))
    table = np.full((num_places, width), PAD, dtype=np.int64)
    if width == largest:  # every row complete (any real building's map)
        table[src, rank] = dst
        return table, None
    listed = rank < width
    table[src[listed], rank[listed]] = dst[listed]
    hub = degree > width
    places = np.nonzero(hub)[0]
    start = np.concatenate([[0], np.cumsum(degree[places])])
    return table, HubLists(places, start, dst[hub[src]], keys)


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
    A hub centre's neighbours are drawn from its complete list (:class:`HubLists`),
    uniformly among the available ones, in O(its degree) per (partition, hub), however many
    rows share it; the other rows use the table.
    """
    if graph.hubs is None:  # every row complete: the table alone
        return _pick_from_table(graph.neighbors, part, centre, available, rng, count, exclude)
    hub = graph.hub_index(centre)
    at_hub = hub >= 0
    if not at_hub.any():
        return _pick_from_table(graph.neighbors, part, centre, available, rng, count, exclude)
    rest = ~at_hub
    chosen = np.full((centre.shape[0], count), PAD, dtype=np.int64)
    found = np.zeros(centre.shape[0], dtype=np.int64)
    chosen[rest], found[rest] = _pick_from_table(
        graph.neighbors, part[rest], centre[rest], available, rng, count, None if exclude is None else exclude[rest]
    )
    chosen[at_hub], found[at_hub] = _pick_at_hubs(
        graph.hubs, part[at_hub], hub[at_hub], available, rng, count, None if exclude is None else exclude[at_hub]
    )
    return chosen, found


def _pick_from_table(
    table: np.ndarray,
    part: np.ndarray,
    centre: np.ndarray,
    available: np.ndarray,
    rng: np.random.Generator,
    count: int,
    exclude: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pick_available_neighbors` over complete table rows."""
    cand = table[centre]  # [P, D]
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


def _pick_at_hubs(
    hubs: HubLists,
    part: np.ndarray,
    hub: np.ndarray,
    available: np.ndarray,
    rng: np.random.Generator,
    count: int,
    exclude: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pick_available_neighbors` for rows whose centre is hub ``hub`` (an index into
    ``hubs.places``): each distinct (partition, hub) gathers its available neighbours once
    (O(K x E) at most); each row then draws ``count`` distinct positions among them."""
    n = available.shape[1]
    pairs, inverse = np.unique(part * hubs.places.size + hub, return_inverse=True)
    inverse = inverse.reshape(-1)
    pair_part, pair_hub = np.divmod(pairs, hubs.places.size)
    first = hubs.start[pair_hub]
    lengths = hubs.start[pair_hub + 1] - first
    owner = np.repeat(np.arange(pairs.size), lengths)
    gathered = np.cumsum(lengths) - lengths
    nbr = hubs.neighbors[np.arange(owner.size) - gathered[owner] + first[owner]]
    free = available.reshape(-1)[pair_part[owner] * n + nbr]
    owner, nbr = owner[free], nbr[free]  # each pair's available neighbours, ascending
    size = np.bincount(owner, minlength=pairs.size)
    offset = (np.cumsum(size) - size)[inverse]
    left = size[inverse]
    used = np.full((hub.size, count + 1), np.iinfo(np.int64).max)  # positions taken, per row
    if exclude is not None and owner.size:
        keys = owner * n + nbr  # sorted: pairs ascending, neighbours ascending within
        target = inverse * n + exclude
        at = np.minimum(np.searchsorted(keys, target), keys.size - 1)
        hit = (exclude >= 0) & (keys[at] == target)
        used[hit, 0] = at[hit] - offset[hit]
        left = left - hit
    draws = rng.random((hub.size, count))
    chosen = np.full((hub.size, count), PAD, dtype=np.int64)
    for slot in range(count):
        ok = left > slot
        remaining = np.maximum(left - slot, 1)
        position = np.minimum((draws[:, slot] * remaining).astype(np.int64), remaining - 1)
        for taken in np.sort(used, axis=1).T:  # the position-th of the positions not yet taken
            position += position >= taken
        chosen[ok, slot] = nbr[offset[ok] + position[ok]]
        used[ok, slot + 1] = position[ok]
    return chosen, np.clip(left, 0, count)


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
        count, orders, size = variants.shape  # scored as one batch of rows: one call, not one per order
        return variants, self.order_score(graph, variants.reshape(count * orders, size)).reshape(count, orders)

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
