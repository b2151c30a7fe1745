"""The K partitions of a map's next revision, from those of the previous one.

While a robot explores, almost every map update adds a place or two, a few edges, or turns
a placeholder into a place; re-running Algorithm 1 on the whole map for that costs the
whole map (12 ms at 139 places, over 500 ms at 10,000 with K = 40). Here every occurrence
of every partition that does not touch the change is kept, and Algorithm 1
(:func:`~topo_spn.graph.partition.greedy_cover`, with the same template order) covers only
the places the others leave free: the *changed* places (new ones, and the ends of every
edge added or removed, including the edges of removed places) grown by their neighbours,
together with every place of an occurrence that touched them. The result is again an
exact cover of the map by connected occurrences matching their templates: a kept
occurrence has no changed place, so none of its edges changed (docs/design.md, "Growing
maps").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.graph.partition import Occurrences, PartitionSet, greedy_cover
from topo_spn.graph.row_tests import any_marked
from topo_spn.graph.sorted_keys import differences, unique_keys
from topo_spn.graph.templates import PAD, PlaceGraph, Template, TemplateError


@dataclass(frozen=True)
class PartitionUpdate:
    """The new partitions; for each of their template groups, ``kept[i]`` [n] the index of
    each occurrence in the previous set's group (-1: new); the ``changed`` places [N]
    (bool, new order) and the number of (partition, place) pairs re-partitioned."""

    partitions: PartitionSet
    kept: tuple[np.ndarray, ...]
    changed: np.ndarray
    repartitioned: int


def index_map(previous_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """[N_previous] the new index of every previous place (-1 where it was removed)."""
    if ids.size == 0:
        return np.full(previous_ids.size, -1, dtype=np.int64)
    if previous_ids.size <= ids.size and np.array_equal(ids[: previous_ids.size], previous_ids):
        return np.arange(previous_ids.size, dtype=np.int64)  # a map that only grew: no search
    order = np.argsort(ids, kind="stable")
    pos = np.minimum(np.searchsorted(ids[order], previous_ids), ids.size - 1)
    return np.where(ids[order][pos] == previous_ids, order[pos], -1).astype(np.int64)


def numbering_kept(new_of_old: np.ndarray) -> bool:
    """Whether every previous place kept its index (``new_of_old`` from :func:`index_map`):
    the map only grew or stayed, so per-place state can keep its rows."""
    return bool(np.array_equal(new_of_old, np.arange(np.size(new_of_old))))


@dataclass(frozen=True)
class StructureChange:
    """What a map's next revision changed in its structure: ``new_of_old`` (see
    :func:`index_map`), the ``changed`` places [N] (bool: new, or gained or lost an edge),
    the edges ``added`` [A, 2] (index pairs into the new revision) and how many edges were
    ``lost`` (removed, or with a removed end)."""

    new_of_old: np.ndarray
    changed: np.ndarray
    added: np.ndarray
    lost: int

    @property
    def only_grew(self) -> bool:
        """Whether every previous place kept its index and every previous edge is still there."""
        return self.lost == 0 and numbering_kept(self.new_of_old)


def structure_change(previous_ids: np.ndarray, previous_edges: np.ndarray, ids: np.ndarray, edges: np.ndarray) -> StructureChange:
    """The :class:`StructureChange` from one revision to the next (``edges`` as index pairs
    into their own revision's ``ids``)."""
    n = ids.size
    new_of_old = index_map(previous_ids, ids)
    changed = np.ones(n, dtype=bool)
    changed[new_of_old[new_of_old >= 0]] = False  # places that existed before
    old = new_of_old[np.asarray(previous_edges, dtype=np.int64).reshape(-1, 2)]
    dangling = (old[:, 0] < 0) | (old[:, 1] < 0)  # edges of removed places: the surviving end changed
    changed[old[dangling].ravel()[old[dangling].ravel() >= 0]] = True
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    removed, added = differences(_edge_keys(old[~dangling], n + 1), _edge_keys(edges, n + 1))
    for moved in (removed, added):
        changed[moved // (n + 1)] = True
        changed[moved % (n + 1)] = True
    added_edges = np.stack([added // (n + 1), added % (n + 1)], axis=1)
    return StructureChange(new_of_old, changed, added_edges, int(dangling.sum()) + removed.size)


def _edge_keys(edges: np.ndarray, base: int) -> np.ndarray:
    """One int64 per undirected edge of ``edges`` [E, 2], whichever way round its ends are."""
    return np.minimum(edges[:, 0], edges[:, 1]) * base + np.maximum(edges[:, 0], edges[:, 1])


def update_partitions(
    previous: PartitionSet,
    new_of_old: np.ndarray,
    changed: np.ndarray,
    graph: PlaceGraph,
    templates: Sequence[Template],
    rng: np.random.Generator,
    grow: int = 1,
) -> PartitionUpdate:
    """Partitions of ``graph`` from ``previous`` (the partitions of the previous revision):
    ``new_of_old`` maps its places to ``graph``'s (-1: removed, see :func:`index_map`),
    ``changed`` [N] marks the places whose edges changed (see :func:`structure_change`).
    Occurrences within ``grow`` hops of a changed place, or holding a removed one, are
    dissolved; ``templates`` (the list ``previous`` was made with) cover what they free."""
    names = [occ.template.name for occ in previous.occurrences]
    if names != [t.name for t in templates]:
        raise TemplateError(f"the previous partitions used templates {names}, not {[t.name for t in templates]}")
    k, n = previous.num_partitions, graph.num_places
    region = np.asarray(changed, dtype=bool).copy()
    for _ in range(grow):
        neighbours = graph.neighbors[region]
        region[neighbours[neighbours >= 0]] = True
    new_of_old = np.asarray(new_of_old, dtype=np.int64)
    # in the previous numbering, with one more entry that PAD slots (-1) read: does a place
    # dissolve its occurrences (in the region, or removed), and its new index
    dissolving = np.append(np.where(new_of_old >= 0, region[np.maximum(new_of_old, 0)], True), False)
    renumbered = np.append(new_of_old, PAD)
    same_numbers = numbering_kept(new_of_old)  # a map that only grew
    # what the kept occurrences leave free: new places in every partition, and the
    # surviving places of the dissolved occurrences (no pass over K x N to find them)
    is_new = np.ones(n, dtype=bool)
    is_new[new_of_old[new_of_old >= 0]] = False
    freed_keys = [(np.arange(k)[:, None] * n + np.nonzero(is_new)[0][None]).ravel()]
    kept_groups = []
    for occ in previous.occurrences:
        keep = ~any_marked(dissolving, occ.places)
        gone = renumbered[occ.places[~keep]]
        rows = np.broadcast_to(occ.partition[~keep, None], gone.shape)
        freed_keys.append(rows[gone >= 0] * n + gone[gone >= 0])
        index = np.nonzero(keep)[0]
        places = np.take(occ.places, index, axis=0)  # 4x occ.places[index] on rows this narrow
        kept_groups.append((index, occ.partition[index], places if same_numbers else renumbered[places]))
    keys = unique_keys(np.concatenate(freed_keys))  # partition-major, as np.nonzero(available) lists them
    freed_part, freed_place = keys // max(n, 1), keys % max(n, 1)
    local, places_of = _local_graph(graph, unique_keys(freed_place))
    available = np.zeros((k, local.num_places), dtype=bool)
    freed = (freed_part, np.searchsorted(places_of, freed_place) if places_of is not None else freed_place)
    available[freed] = True
    found = [greedy_cover(local, t, available, rng, freed) for t in templates]
    if places_of is not None:
        found = [(part, np.where(places >= 0, places_of[np.maximum(places, 0)], PAD)) for part, places in found]
    repartitioned = int(keys.size)
    occurrences, kept = [], []
    for template, (old_index, part, places), (new_part, new_places) in zip(templates, kept_groups, found):
        occurrences.append(Occurrences(template, np.concatenate([part, new_part]), np.concatenate([places, new_places])))
        kept.append(np.concatenate([old_index, np.full(new_part.size, -1, dtype=np.int64)]))
    return PartitionUpdate(PartitionSet(n, k, tuple(occurrences)), tuple(kept), np.asarray(changed, dtype=bool), repartitioned)


def _local_graph(graph: PlaceGraph, places: np.ndarray) -> tuple[PlaceGraph, np.ndarray | None]:
    """The graph Algorithm 1 needs to cover ``places`` (sorted; the places some partition left
    free): those places, in the same order, and one more that stands for every place outside
    them, never available (so a place keeps its degree: ``isolated`` still means no edge).
    Its arrays are as large as the freed region, not the map: every pass of Algorithm 1 over
    (partition, place) pairs then costs K x the region. Returns the graph and the global
    index of each of its places (None: ``graph`` itself, when it has hubs, whose complete
    neighbour lists are global)."""
    if graph.hubs is not None:
        return graph, None
    local_of = np.full(graph.num_places, places.size, dtype=np.int64)  # outside: the stand-in
    local_of[places] = np.arange(places.size)
    rows = graph.neighbors[places]
    table = np.vstack([np.where(rows >= 0, local_of[np.maximum(rows, 0)], PAD), np.full((1, rows.shape[1]), PAD)])
    return PlaceGraph(places.size + 1, table), places
