"""Algorithm 1 of the thesis (greedy random partition of a graph by a template), vectorised.

Algorithm 1 draws random pivots one at a time and lets the template grab free places around
each. Run literally, that is one interpreter step per place per partition: 400,000 steps
for a 10,000-place map with K = 40. Here all K partitions advance together in *rounds*: in
each round every free place of every partition that can still match is a pivot and
proposes an occurrence (the template's vectorised ``match_graph``); each proposal gets a
priority, and a proposal is accepted when it has the highest priority at every place it
uses. Accepted proposals are disjoint, the globally best one always wins, and rounds
continue until no free pivot can match: the result is a maximal greedy packing, the
parallel form of Algorithm 1's random pivot order. A pivot that cannot match never will
(free places only get fewer), so each round only revisits the last round's losers; a map
needs some 5-20 rounds per template, each a few numpy passes over the pivots.

Priorities are random, plus one for every *critical* place of the proposal: a place with
at most one free neighbour, which is stranded as a singleton unless it is taken now (the
Karp-Sipser rule for matchings). On the COLD maps this cuts the places left to singletons
from 16 % to 11 % per partition, and the template SPNs see (and give) more context: on a
Stockholm -> Freiburg completion test (20 % hidden), doorway accuracy went from 0.00 to
0.19 and macro-class accuracy from 0.68 to 0.76.

Templates are applied in order (largest first); each covers what the previous ones left.
The list ends with the singleton, so every partition covers every place exactly once,
which is what makes the instance SPN (a product over a partition's occurrences) valid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.graph.sorted_keys import unique_keys_inverse
from topo_spn.graph.templates import PAD, LinkedPair, PlaceGraph, Template, TemplateError

FEW_NEIGHBOURS = 2**16  # free places x max degree up to which free degrees are counted in one pass


class PartitionError(RuntimeError):
    """A partition does not cover every place exactly once (a bug, never a data problem), so
    deliberately not a :class:`~topo_spn.errors.TopoSpnError`: commands must not report it as bad input."""


@dataclass(frozen=True)
class Occurrences:
    """Every occurrence of one template over all partitions of a map.

    ``partition`` [n] says which partition each occurrence belongs to; ``places`` [n, size]
    holds place indices in slot order (PAD in empty slots).
    """

    template: Template
    partition: np.ndarray
    places: np.ndarray

    def __len__(self) -> int:
        return int(self.partition.shape[0])

    def slots_reading(self, row: int) -> np.ndarray:
        """[n, size] ``places`` with every empty slot pointing at ``row`` instead (the row of
        ones, or of zeros, that inference keeps after the places' own)."""
        return np.where(self.places >= 0, self.places, row)


@dataclass(frozen=True)
class PartitionSet:
    """K partitions of one map, grouped by template (the instance SPN's index tensors)."""

    num_places: int
    num_partitions: int
    occurrences: tuple[Occurrences, ...]

    def occurrences_per_partition(self) -> np.ndarray:
        """[K] number of occurrences of each partition (fewer = larger templates used)."""
        counts = np.zeros(self.num_partitions, dtype=np.int64)
        for occ in self.occurrences:
            counts += np.bincount(occ.partition, minlength=self.num_partitions)
        return counts

    def covered_by(self, name: str) -> np.ndarray:
        """[K, N] bool: places covered by an occurrence of the template ``name``."""
        covered = np.zeros((self.num_partitions, self.num_places), dtype=bool)
        for occ in self.occurrences:
            if occ.template.name == name:
                rows = np.broadcast_to(occ.partition[:, None], occ.places.shape)
                mask = occ.places >= 0
                covered[rows[mask], occ.places[mask]] = True
        return covered

    def check_exact_cover(self) -> None:
        """Raise :class:`PartitionError` unless each partition covers each place exactly once."""
        count = np.zeros((self.num_partitions, self.num_places), dtype=np.int64)
        for occ in self.occurrences:
            rows = np.broadcast_to(occ.partition[:, None], occ.places.shape)
            mask = occ.places >= 0
            np.add.at(count, (rows[mask], occ.places[mask]), 1)
        if np.any(count != 1):
            k, v = np.argwhere(count != 1)[0]
            raise PartitionError(f"partition {k} covers place {v} {count[k, v]} times")


# ---------------------------------------------------------------------- Algorithm 1
def greedy_cover(
    graph: PlaceGraph,
    template: Template,
    available: np.ndarray,
    rng: np.random.Generator,
    candidates: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1 for one template on all partitions at once.

    ``available`` [K, N] is updated in place (used places become False). Returns
    (partition [n], places [n, size]) of the accepted occurrences. ``candidates``
    (partition, place) lists every available pair when the caller knows them (a map's next
    revision frees few: :mod:`topo_spn.graph.partition_update`); default: found in ``available``.
    """
    part, pivot = np.nonzero(available) if candidates is None else _still_available(available, *candidates)
    if isinstance(template, LinkedPair):
        return _cover_hierarchy(graph, template, available, rng, (part, pivot))
    num_parts, n = available.shape
    flat_available = available.reshape(-1)
    free = _free_degree(graph, available, part, pivot)
    found_parts, found_places = [], []
    while part.size:
        places, ok = template.match_graph(graph, part, pivot, available, rng)
        part, places = part[ok], places[ok]
        if part.size == 0:
            break
        # Free places only ever get fewer, so a pivot that cannot match now never will:
        # the next round's pivots are this round's matching pivots that are still free.
        pivot = pivot[ok]
        used = places >= 0
        slots = np.where(used, part[:, None] * n + places, num_parts * n)  # PAD -> a dummy slot
        critical = (free[slots] <= 1) & used
        priority = rng.random(part.size) + critical.sum(axis=1)
        wins = np.all((_best_priority(slots, priority, num_parts * n + 1) == priority[:, None]) | ~used, axis=1)
        taken = slots[wins][used[wins]]
        flat_available[taken] = False
        free -= _neighbour_counts(graph, taken, num_parts * n + 1)
        found_parts.append(part[wins])
        found_places.append(places[wins])
        still = ~wins & flat_available[part * n + pivot]
        part, pivot = part[still], pivot[still]
    return _concat(found_parts, found_places, template.size)


def _still_available(available: np.ndarray, part: np.ndarray, place: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keep = available[part, place]
    return part[keep], place[keep]


def _best_priority(slots: np.ndarray, priority: np.ndarray, size: int) -> np.ndarray:
    """[n, size] the highest priority proposed for each proposal's slots (flat indices below
    ``size``): over a dense table of every slot when the proposals are many, over the
    distinct slots when they are few (a revision's repair: no pass over K x N)."""
    repeated = np.repeat(priority, slots.shape[1])
    if slots.size * 8 >= size:
        best = np.full(size, -1.0)
        np.maximum.at(best, slots.ravel(), repeated)
        return best[slots]
    distinct, _, inverse = unique_keys_inverse(slots)
    best = np.full(distinct.size, -1.0)
    np.maximum.at(best, inverse.ravel(), repeated)
    return best[inverse.reshape(slots.shape)]


def _free_degree(graph: PlaceGraph, available: np.ndarray, part: np.ndarray, place: np.ndarray) -> np.ndarray:
    """[K * N + 1] free neighbours of each free (partition, place) — the pairs ``part``,
    ``place`` — flat (0 elsewhere; the last entry is a dummy). Counted at the free places
    only: a map's next revision leaves few of them, a fresh partitioning all."""
    num_parts, n = available.shape
    free = np.zeros(num_parts * n + 1, dtype=np.int64)
    neighbors = graph.neighbors[place]
    if neighbors.size <= FEW_NEIGHBOURS:  # a revision's repair: one pass, not D (0.6 -> 0.3 ms per update)
        free[part * n + place] = ((neighbors >= 0) & available[part[:, None], np.maximum(neighbors, 0)]).sum(axis=1)
        return free
    for column in neighbors.T:  # D passes: no [free places, D] temporary
        valid = column >= 0
        free[part * n + place] += valid & available[part, np.maximum(column, 0)]
    return free


def _neighbour_counts(graph: PlaceGraph, taken: np.ndarray, size: int) -> np.ndarray:
    """For flat (partition, place) indices ``taken``: how many of them neighbour each flat index."""
    n = graph.num_places
    part, place = np.divmod(taken, n)
    nbrs = graph.neighbors[place]  # [T, D]
    flat = (part[:, None] * n + nbrs)[nbrs >= 0]
    return np.bincount(flat, minlength=size)


def _cover_hierarchy(
    graph: PlaceGraph,
    template: LinkedPair,
    available: np.ndarray,
    rng: np.random.Generator,
    candidates: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Two levels: inner occurrences (e.g. paths) on the map, then pairs of linked ones on
    the graph of inner occurrences (recursively, for nested hierarchies).

    The supergraph of all K partitions' inner occurrences is one disjoint union, so the
    outer level runs as a single "partition". Inner occurrences left unpaired give their
    places back, for the smaller templates that follow to cover.
    """
    num_parts, n = available.shape
    inner_part, inner_places = greedy_cover(graph, template.inner, available, rng, candidates)
    if inner_part.size == 0:
        return _concat([], [], template.size)
    num_paths = inner_part.size
    owner = np.full(num_parts * n + 1, PAD, dtype=np.int64)  # flat (partition, place) -> path
    owner[inner_part[:, None] * n + inner_places] = np.arange(num_paths)[:, None]
    nbrs = graph.neighbors[inner_places].reshape(num_paths, -1)  # [paths, 3 D]
    linked = owner[np.where(nbrs >= 0, inner_part[:, None] * n + nbrs, num_parts * n)]
    linked[linked == np.arange(num_paths)[:, None]] = PAD
    super_free = np.ones((1, num_paths), dtype=bool)
    _, pairs = greedy_cover(PlaceGraph(num_paths, linked), template.outer, super_free, rng)
    free_paths = np.nonzero(super_free[0])[0]
    available.reshape(-1)[(inner_part[free_paths, None] * n + inner_places[free_paths]).ravel()] = True
    places = inner_places[pairs].reshape(-1, template.size)
    return inner_part[pairs[:, 0]], template.best_order(graph, places)


def _concat(parts: list[np.ndarray], places: list[np.ndarray], size: int) -> tuple[np.ndarray, np.ndarray]:
    if not parts:
        return np.zeros(0, dtype=np.int64), np.zeros((0, size), dtype=np.int64)
    return np.concatenate(parts).astype(np.int64), np.concatenate(places).astype(np.int64)


def partition_graph(
    graph: PlaceGraph,
    templates: Sequence[Template],
    partitions: int,
    rng: np.random.Generator,
    attempts: int | None = None,
) -> PartitionSet:
    """K = ``partitions`` partitions of ``graph``, each covering every place exactly once.

    ``attempts`` (default K) partitions are drawn and the K with the fewest occurrences are
    kept: fewer occurrences means more places sit in large templates, the coverage that
    matters for the model. Templates are applied in list order; the list must end with the
    singleton (see :func:`~topo_spn.graph.templates.template_list`).
    """
    if partitions < 1:
        raise TemplateError(f"need at least one partition, got {partitions}")
    attempts = partitions if attempts is None else attempts
    if attempts < partitions:
        raise TemplateError(f"attempts ({attempts}) must be at least the number of partitions ({partitions})")
    if not templates or templates[-1].name != "singleton":
        raise TemplateError("the template list must end with the singleton")
    available = np.ones((attempts, graph.num_places), dtype=bool)
    found = [greedy_cover(graph, t, available, rng) for t in templates]
    keep = np.arange(attempts)
    if attempts > partitions:
        counts = np.zeros(attempts, dtype=np.int64)
        for part, _ in found:
            counts += np.bincount(part, minlength=attempts)
        keep = np.lexsort((rng.random(attempts), counts))[:partitions]  # ties broken at random
    renumber = np.full(attempts, -1, dtype=np.int64)
    renumber[keep] = np.arange(keep.size)
    occurrences = []
    for template, (part, places) in zip(templates, found):
        sel = renumber[part] >= 0
        occurrences.append(Occurrences(template, renumber[part[sel]], places[sel]))
    return PartitionSet(graph.num_places, partitions, tuple(occurrences))


def uncovered_vs_attempts(
    graph: PlaceGraph, template: Template, max_attempts: int, rng: np.random.Generator
) -> np.ndarray:
    """[max_attempts] number of places that none of the first n attempts of Algorithm 1 with
    ``template`` alone covers, n = 1..max_attempts (the thesis' figure of partition attempts
    vs uncovered nodes): it drops fast, so a few partitions see almost every place in context."""
    available = np.ones((max_attempts, graph.num_places), dtype=bool)
    greedy_cover(graph, template, available, rng)
    return np.logical_and.accumulate(available, axis=0).sum(axis=1)
