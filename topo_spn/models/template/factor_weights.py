"""What map-wide BP weighs its factors with: edge-normalised exponents and the unary sums.

Two numbers per map structure depend on all K partitions at once (docs/design.md, "Map-wide
beliefs"): every occurrence's exponent ``alpha_g``, ``strength`` times the mean over the map
edges inside it of 1 / (the number of occurrences, over all partitions, holding that edge),
and every place's unary, the sum over its K occurrences of their slot log-marginals / K.
Computed from scratch they cost passes over every (partition, place) pair: 20 ms of a
10,000-place map's update with K = 40. A growing map's next revision keeps almost every
occurrence (:mod:`topo_spn.graph.partition_update`), so both are updated here from the
previous revision's instead:

* an edge's coverage changes only by the occurrences that were dissolved or are new (an edge
  inside a kept occurrence of partition k stays inside it, an edge between two kept ones stays
  between them), so it moves by the dissolved ones' internal edges and the new ones';
* an occurrence's exponent changes only if one of its internal edges changed coverage, so
  only the new occurrences and the kept ones touching such an edge are recomputed;
* a place's unary sum loses the dissolved occurrences' slot marginals and gains the new
  ones' (in float64, so that a long run of updates does not drift from a fresh sum).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from topo_spn.graph.partition import PartitionSet
from topo_spn.graph.row_tests import any_marked
from topo_spn.graph.sorted_keys import unique_keys


@dataclass(frozen=True)
class FactorWeights:
    """``edge_keys`` [E] the map's distinct edges ascending (``low * (N + 1) + high``),
    ``coverage`` [E] how many occurrences over all partitions hold each, ``alphas`` per
    template group [n] each occurrence's exponent, ``log_unary_sum`` [N, C] (float64) the
    sum over partitions of each place's slot log-marginal / K."""

    num_places: int
    edge_keys: np.ndarray
    coverage: np.ndarray
    alphas: tuple[np.ndarray, ...]
    log_unary_sum: Tensor


@dataclass(frozen=True)
class WeightsUpdate:
    """Weights of the next revision and, per template group, the kept occurrences whose
    exponent was recomputed (``recomputed[g]`` [n] bool; new occurrences are not marked)."""

    weights: FactorWeights
    recomputed: tuple[np.ndarray, ...]


def factor_weights(partitions: PartitionSet, edges: np.ndarray, log_qs: Sequence[Tensor], strength: float) -> FactorWeights:
    """The weights of ``partitions`` from scratch; ``log_qs[g]`` [|T|, C] is the slot
    log-marginals of group g's template.

    An edge is inside an occurrence of partition k when both its ends belong to the same
    one: with each partition's owner of every place, that is K comparisons per edge (no
    search over the occurrences' place pairs)."""
    n, k = partitions.num_places, partitions.num_partitions
    keys = edge_keys(edges, n)
    sizes = [len(occ) for occ in partitions.occurrences]
    coverage = np.zeros(keys.size, dtype=np.int64)
    alphas = [np.zeros(size) for size in sizes]
    if keys.size and n:  # templates are connected: no edges, no multi-place occurrences
        owner = np.empty((n + 1, k), dtype=np.int64)  # global occurrence of each (place, partition); row n: PAD
        offset = 0
        for occ in partitions.occurrences:
            owner[occ.places, occ.partition[:, None]] = offset + np.arange(len(occ))[:, None]  # PAD (-1) writes row n
            offset += len(occ)
        ends = owner[keys // (n + 1)]  # [E, K]
        same = (ends == owner[keys % (n + 1)]).ravel()  # edge inside an occurrence of that partition
        holder = ends.ravel()[same]
        edge = np.repeat(np.arange(keys.size), k)[same]
        coverage = np.bincount(edge, minlength=keys.size)
        total = np.bincount(holder, weights=1.0 / coverage[edge], minlength=offset)
        count = np.bincount(holder, minlength=offset)
        alphas = list(np.split(strength * total / np.maximum(count, 1), np.cumsum(sizes)[:-1]))
    c = log_qs[0].shape[1] if log_qs else 0
    log_unary_sum = torch.zeros(n + 1, c, dtype=torch.float64)
    if log_qs:  # group by group: padding every occurrence to the widest template costs more here than the calls
        table = _slot_table(log_qs)
        for g, occ in enumerate(partitions.occurrences):
            _add_unaries(log_unary_sum, _SlotRows(occ.places, np.full(len(occ), g)), table, 1.0 / k)
    return FactorWeights(n, keys, coverage, tuple(alphas), log_unary_sum[:n])


def updated_factor_weights(
    previous: FactorWeights,
    previous_partitions: PartitionSet,
    partitions: PartitionSet,
    edges: np.ndarray,
    kept: Sequence[np.ndarray],
    new_of_old: np.ndarray,
    log_qs: Sequence[Tensor],
    strength: float,
) -> WeightsUpdate:
    """The weights of ``partitions`` from ``previous`` (those of ``previous_partitions``):
    ``kept[g]`` [n] the index of each occurrence of group g in the previous group (-1:
    new), ``new_of_old`` the new index of every previous place (-1: removed). Equal to
    :func:`factor_weights` of ``partitions`` up to float rounding (see the module docstring)."""
    n, k = partitions.num_places, partitions.num_partitions
    keys = edge_keys(edges, n)
    renumbered = np.append(np.asarray(new_of_old, dtype=np.int64), -1)  # PAD (-1) reads -1
    old_n = previous.num_places
    old_low, old_high = renumbered[previous.edge_keys // (old_n + 1)], renumbered[previous.edge_keys % (old_n + 1)]
    survived = (old_low >= 0) & (old_high >= 0)
    position, found = _positions(keys, _pair_keys(old_low[survived], old_high[survived], n))
    edge_of_old = np.full(previous.edge_keys.size, -1, dtype=np.int64)  # each previous edge's position now
    edge_of_old[np.nonzero(survived)[0][found]] = position[found]
    coverage = np.zeros(keys.size, dtype=np.int64)
    coverage[position[found]] = previous.coverage[survived][found]
    log_unary_sum = torch.zeros(n + 1, previous.log_unary_sum.shape[1], dtype=torch.float64)
    moved = renumbered[:old_n] >= 0
    log_unary_sum[renumbered[:old_n][moved]] = previous.log_unary_sum[torch.from_numpy(moved)]
    dissolved, added = [], []
    for old, occ, rows in zip(previous_partitions.occurrences, partitions.occurrences, kept):
        gone_rows = np.ones(len(old), dtype=bool)
        gone_rows[rows[rows >= 0]] = False
        dissolved.append(np.take(old.places, np.nonzero(gone_rows)[0], axis=0))  # np.take: 4x fancy indexing on narrow rows
        added.append(np.take(occ.places, np.nonzero(rows < 0)[0], axis=0))
    dissolved_rows, added_rows = _SlotRows.of(dissolved), _SlotRows.of(added)
    if log_qs:
        table = _slot_table(log_qs)
        _add_unaries(log_unary_sum, dissolved_rows.renumbered(renumbered), table, -1.0 / k)  # removed places: -1
        _add_unaries(log_unary_sum, added_rows, table, 1.0 / k)
    gone = edge_of_old[_internal_edges(dissolved_rows.places, previous.edge_keys, old_n)[1]]  # edges they counted
    gone = gone[gone >= 0]
    new = _internal_edges(added_rows.places, keys, n)[1]
    np.add.at(coverage, gone, -1)
    np.add.at(coverage, new, 1)
    touched = np.zeros(n + 1, dtype=bool)  # ends of the edges whose coverage changed; row n: PAD
    changed_edges = unique_keys(np.concatenate([gone, new]))
    touched[keys[changed_edges] // (n + 1)] = True
    touched[keys[changed_edges] % (n + 1)] = True
    alphas, recomputed, redo = [], [], []
    for previous_alpha, occ, rows in zip(previous.alphas, partitions.occurrences, kept):
        alpha = np.zeros(rows.size)
        alpha[rows >= 0] = previous_alpha[rows[rows >= 0]]
        again = (rows >= 0) & any_marked(touched, occ.places)
        redo.append(np.nonzero(again | (rows < 0))[0])
        alphas.append(alpha)
        recomputed.append(again)
    redo_rows = _SlotRows.of([np.take(occ.places, rows, axis=0) for occ, rows in zip(partitions.occurrences, redo)])
    means = np.split(_mean_inverse_coverage(redo_rows.places, keys, coverage, n) * strength, np.cumsum([r.size for r in redo])[:-1])
    for alpha, rows, mean in zip(alphas, redo, means):
        alpha[rows] = mean
    weights = FactorWeights(n, keys, coverage, tuple(alphas), log_unary_sum[:n])
    return WeightsUpdate(weights, tuple(recomputed))


def edge_keys(edges: np.ndarray, num_places: int) -> np.ndarray:
    """[E] the distinct edges of ``edges`` [E, 2] (index pairs; self-loops dropped) as sorted keys."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    low, high = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    return unique_keys(_pair_keys(low, high, num_places)[low != high])


def _pair_keys(low: np.ndarray, high: np.ndarray, num_places: int) -> np.ndarray:
    return np.minimum(low, high) * (num_places + 1) + np.maximum(low, high)


def _positions(keys: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each of ``queries`` is in the sorted ``keys``, and whether it is there."""
    position = np.minimum(np.searchsorted(keys, queries), max(keys.size - 1, 0))
    found = keys[position] == queries if keys.size else np.zeros(queries.size, dtype=bool)
    return position, found


def _internal_edges(places: np.ndarray, keys: np.ndarray, num_places: int) -> tuple[np.ndarray, np.ndarray]:
    """(row, edge position) of every map edge joining two slots of the same row of
    ``places`` [m, |T|] (-1: empty slot or a place not in the map)."""
    size = places.shape[1]
    first, second = np.triu_indices(size, 1)
    a, b = places[:, first], places[:, second]
    row = np.broadcast_to(np.arange(places.shape[0])[:, None], a.shape)
    both = (a >= 0) & (b >= 0)
    position, found = _positions(keys, _pair_keys(a[both], b[both], num_places))
    return row[both][found], position[found]


def _mean_inverse_coverage(places: np.ndarray, keys: np.ndarray, coverage: np.ndarray, num_places: int) -> np.ndarray:
    """[m] the mean over each row's internal edges of 1 / coverage (0: no internal edge)."""
    row, edge = _internal_edges(places, keys, num_places)
    total = np.bincount(row, weights=1.0 / coverage[edge], minlength=places.shape[0])
    return total / np.maximum(np.bincount(row, minlength=places.shape[0]), 1)


@dataclass(frozen=True)
class _SlotRows:
    """Occurrences of several template groups as one batch: ``places`` [m, W] (-1: empty
    slot, W the widest template) and each row's ``group`` [m]. One pass over all groups'
    rows instead of one per group: a growing map's update touches few occurrences of each,
    so the calls cost more than the work (the weights' update of a 150-place map took 2.5 ms
    group by group, 1.5 ms batched)."""

    places: np.ndarray
    group: np.ndarray

    @classmethod
    def of(cls, per_group: Sequence[np.ndarray]) -> _SlotRows:
        width = max((p.shape[1] for p in per_group), default=1)
        places = np.full((sum(p.shape[0] for p in per_group), width), -1, dtype=np.int64)
        start = 0
        for p in per_group:
            places[start : start + p.shape[0], : p.shape[1]] = p
            start += p.shape[0]
        group = np.repeat(np.arange(len(per_group)), [p.shape[0] for p in per_group])
        return cls(places, group)

    def renumbered(self, renumbered: np.ndarray) -> _SlotRows:
        """The same rows with places renumbered (``renumbered[-1]`` must be -1: empty slots stay)."""
        return _SlotRows(renumbered[self.places], self.group)


def _slot_table(log_qs: Sequence[Tensor]) -> Tensor:
    """[G, W, C] (float64) every group's slot log-marginals, zero past its template's slots."""
    width = max(q.shape[0] for q in log_qs)
    table = torch.zeros(len(log_qs), width, log_qs[0].shape[1], dtype=torch.float64)
    for g, log_q in enumerate(log_qs):
        table[g, : log_q.shape[0]] = log_q.to(torch.float64)
    return table


def _add_unaries(log_unary_sum: Tensor, rows: _SlotRows, table: Tensor, scale: float) -> None:
    """Add ``scale`` x each row's slot log-marginals (``table`` [G, W, C] of its group) at its
    filled slots (-1: skipped) to ``log_unary_sum`` [N + 1, C]."""
    filled = rows.places >= 0
    if not filled.any():
        return
    width = table.shape[1]
    entry = (rows.group[:, None] * width + np.arange(rows.places.shape[1]))[filled]  # row of the flat [G * W, C] table
    log_unary_sum.index_add_(0, torch.from_numpy(rows.places[filled]), table.reshape(-1, table.shape[2])[torch.from_numpy(entry)] * scale)
