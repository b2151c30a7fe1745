"""A template SPN as a factor of map-wide BP: its slot marginals and its slot sums.

Loopy BP (:mod:`topo_spn.models.template.map_beliefs`) asks every factor, many times per query, for
``dS_T/dlam_s(c)``: the template's probability mass with slot s in state c, every other
slot weighted by its incoming message. The template SPN gives all slots at once in one
upward and backward pass. For a small template the same numbers come from its joint table
(``C ** |T|`` entries, tabulated once from the SPN, so exactly the same distribution):
a pair's slot sums are two matrix products and a three-place path's three contractions,
a handful of operations instead of an SPN pass's dozens. A contraction per slot costs the
whole table per row, so it serves templates of at most three places only. Measured
(random template SPNs, ``max(5, C)`` sums, one thread, 500 / 20,000 rows): a pair with
5 classes 0.12 / 0.87 ms as a table against 0.78 / 4.3 ms as SPN passes, a three with 10
classes 0.37 / 19 ms against 1.7 / 55 ms; but four places with 5 classes 49 ms against
24 ms and five with 4 classes 119 ms against 59 ms at 20,000 rows, so larger templates
are contracted otherwise (docs/design.md, "Map-wide beliefs").

A larger template whose joint is small enough is tabulated too, and contracted as two
halves: the outer product of the first half's slots times the table (one matrix product,
[B, C^h] x [C^h, C^(|T|-h)]) leaves each row a table over the second half, whose slot sums
are a small per-row sweep, and likewise the other way round. The matrix products have a
long inner dimension, so they run at BLAS speed, where the sweep below starts with a
product whose inner dimension is C and writes [B, C^(|T|-1)]. Measured for the default
model's six-place template (4 classes, one thread): 0.22 / 0.59 / 1.8 / 8.6 / 20 ms at
100 / 500 / 2,000 / 8,000 / 20,000 rows against 1.3 / 2.7 / 10 / 40 / 96 ms as SPN passes
and 0.51 / 1.9 / 5.9 ms at 100 / 256 / 1,000 rows swept. On a handful of rows the sweep's
fewer operations win (0.11 against 0.14 ms at 2 rows; even at 8): hence
``SMALL_BATCH_ENTRIES`` (docs/design.md, "Map-wide beliefs"). A table of two equal halves
(six slots, or four) is read on small and middling batches by leave-one-out products instead
(:func:`_leave_one_out_slot_sums`), in fewer operations than either: up to ``HALVES_ENTRIES``.

The sweep (one contraction down the slots and one back up, reverse mode, every slot in one
sweep) also beats the per-slot contractions of a pair's or a three's table while a
batch is small: ``torch.einsum`` costs its setup per call. Measured (4 classes, one thread):
a three at 5 / 500 / 4,000 / 10,000 rows 0.12 / 0.22 / 1.01 / 2.34 ms swept against 0.30 /
0.41 / 0.98 / 2.09 ms as einsums; a pair 0.02 / 0.04 / 0.27 / 0.62 ms against 0.07 / 0.16 /
0.38 / 0.73 ms. Hence ``SWEPT_ENTRIES``, where the two cross for a three.

Smaller batches of a pair or a three, the usual BP update on a growing map, take fewer
operations still: each slot's leave-one-out product of its mates' ``lam`` (one or two
gathers) times the table re-laid per slot (:func:`slot_matrix`), one matrix product for
every slot. Measured (one thread, 2026-12-24): a three with 4 classes 0.008 / 0.014 / 0.027
/ 0.073 ms at 1 / 90 / 300 / 1,000 rows against 0.028 / 0.036 / 0.054 / 0.12 ms swept, a pair
0.005 / 0.006 / 0.017 ms at 1 / 90 / 1,000 rows against 0.010 / 0.013 / 0.036; its product is
block-diagonal, |T| times the work it needs, so a three falls behind the sweep past about
2^16 rows x entries (1.6 against 0.46 ms at 5,000 rows; with 10 classes 0.067 against 0.059
at 90 rows): ``SMALL_TABLE_ENTRIES``.
"""

from __future__ import annotations

import functools
import itertools
import string
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from topo_spn.spn.model import SPN, LogWeights

TABLE_ENTRIES = 2**15  # a template is tabulated when its joint has at most this many states (memory)
TABLE_SLOTS = 3  # a table of at most this many slots is read by leave-one-out products ...
SMALL_TABLE_ENTRIES = 2**16  # ... up to this many rows x entries, then swept ...
SWEPT_ENTRIES = 2**18  # ... then, past this many, contracted slot by slot
SMALL_BATCH_ENTRIES = 2**15  # a larger table is swept up to this many rows x entries, split in halves beyond ...
HALVES_ENTRIES = 2**21  # ... except that a table of two equal halves is read by leave-one-out products up to here
MPE_TABLE_ENTRIES = 2**21  # the MPE of up to this many rows x entries is read from the log max table (table_mpe)


@dataclass(frozen=True)
class TemplateFactor:
    """One template's SPN and weights, its slot marginals ``log q_{T,s}`` [|T|, C] and, where
    it is small enough, its joint table [C] * |T| (``None``: slot sums come from SPN passes)
    and its log max table [C] * |T|: ``log max_y P(x, y)`` of every assignment x, the
    thesis MPE's value on complete evidence (see :func:`table_mpe`)."""

    spn: SPN
    weights: LogWeights
    log_slot_marginals: Tensor
    inverse_slot_marginals: Tensor  # 1 / q_{T,s}: BP divides its slot sums by them
    table: Tensor | None
    log_max_table: Tensor | None = None
    prepared: Tensor | None = None  # the table laid out for its slot sums, where its path has such a form (prepared_table())

    @classmethod
    def of(cls, spn: SPN, weights: LogWeights | None = None, tabulate: bool | None = None) -> TemplateFactor:
        """The factor of ``spn`` (frozen ``weights`` by default), tabulated if ``tabulate``,
        never if False; default: within ``TABLE_ENTRIES`` joint states."""
        weights = spn.frozen_log_weights() if weights is None else weights
        size, c = spn.num_vars, spn.num_states
        table, log_max_table = None, None
        if c**size <= TABLE_ENTRIES if tabulate is None else tabulate:
            states = torch.tensor(list(itertools.product(range(c), repeat=size)))
            one_hot = torch.nn.functional.one_hot(states, c).to(spn.dtype)
            with torch.no_grad():
                table = spn.log_likelihood(one_hot, weights).exp().reshape((c,) * size)
            log_max_table = spn.max_log_value(one_hot, weights).reshape((c,) * size)
        ones = torch.ones(1, size, c, dtype=spn.dtype)
        _, grad = spn.log_likelihood_and_grad(ones, weights)
        q = grad[0] / grad[0].sum(dim=1, keepdim=True)
        q = q.clamp_min(1e-30)
        prepared = prepared_table(table) if table is not None else None
        return cls(spn, weights, q.log(), 1 / q, table, log_max_table, prepared)

    def slot_sums(self, lam: Tensor) -> Tensor:
        """``dS_T/dlam`` [B, |T|, C] for evidence ``lam`` [B, |T|, C]: entry (b, s, c) sums the
        joint over every assignment with slot s in state c, each weighted by the product of
        the other slots' ``lam`` (S_T is multilinear, so ``lam_s`` itself does not enter)."""
        if self.table is None or lam.shape[1] == 1:
            log_value, grad = self.spn.log_likelihood_and_grad(lam, self.weights)  # grad of log S_T
            return grad * log_value.exp()[:, None, None]
        return table_slot_sums(self.table, lam, self.prepared)


def table_slot_sums(table: Tensor, lam: Tensor, prepared: Tensor | None = None) -> Tensor:
    """Slot sums [B, |T|, C] (see :meth:`TemplateFactor.slot_sums`) of a joint ``table``
    [C] * |T| (|T| >= 2) under ``lam`` [B, |T|, C], by the cheapest contraction for the
    table's slots and the batch (see the module docstring). ``prepared``: the table's
    :func:`prepared_table` where already known."""
    size = lam.shape[1]
    entries = lam.shape[0] * table.numel()
    if size > TABLE_SLOTS:
        if size % 2 == 0 and entries <= HALVES_ENTRIES:
            return _leave_one_out_slot_sums(table, lam, prepared)
        return _swept_slot_sums(table, lam) if entries <= SMALL_BATCH_ENTRIES else _split_slot_sums(table, lam)
    if entries <= SMALL_TABLE_ENTRIES:
        mates = _mates_product(lam.reshape(lam.shape[0], -1), _mate_indices(size, 1, table.shape[0]))
        return (mates @ (slot_matrix(table) if prepared is None else prepared)).view(lam.shape)
    if entries <= SWEPT_ENTRIES:
        return _swept_slot_sums(table, lam)
    letters = string.ascii_letters[:size]
    operands = [lam[:, t] for t in range(size)]
    sums = []
    for s in range(size):
        others = [t for t in range(size) if t != s]
        spec = f"{letters}," + ",".join(f"z{letters[t]}" for t in others) + f"->z{letters[s]}"
        sums.append(torch.einsum(spec, table, *(operands[t] for t in others)))
    return torch.stack(sums, dim=1)


def prepared_table(table: Tensor) -> Tensor | None:
    """What the slot sums of ``table`` multiply by on their usual path, computed once per
    factor: a table of at most ``TABLE_SLOTS`` slots re-laid per slot (:func:`slot_matrix`),
    one of two equal halves as the matrices between them (:func:`halves_matrices`); None
    for the others."""
    size = table.dim()
    if size <= TABLE_SLOTS:
        return slot_matrix(table)
    return halves_matrices(table) if size % 2 == 0 else None


def slot_matrix(table: Tensor) -> Tensor:
    """[|T| * C^(|T|-1), |T| * C] the joint ``table`` [C] * |T| re-laid so that the slot
    sums of a small table are one matrix product: block s holds the table with slot s's
    state as the column and its mates' states (first slowest) as the row, so that the
    leave-one-out products of slot s's mates (:func:`_mate_indices`) times block s are its
    sums. Block-diagonal, so |T| times the work it needs; on the batches it serves
    (``SMALL_TABLE_ENTRIES``) one product's setup still costs more than that."""
    size, c = table.dim(), table.shape[0]
    layout = _slot_layout(size, c)  # [|T|, C, C^(|T|-1)]
    slot, state, mates = torch.meshgrid(*(torch.arange(n) for n in layout.shape), indexing="ij")
    matrix = table.new_zeros(size * c ** (size - 1), size * c)
    matrix[slot * layout.shape[2] + mates, slot * c + state] = table.reshape(-1)[layout]
    return matrix


@functools.lru_cache(maxsize=16)
def _slot_layout(size: int, c: int) -> Tensor:
    """[|T|, C, C^(|T|-1)] the table [C] * |T| re-laid per slot: for slot s in state x, the
    flat entries of every assignment of its mates (first slowest). Read by
    :func:`slot_matrix` and by the halves' tables of :func:`_leave_one_out_slot_sums`."""
    return torch.tensor(
        [
            [[_entry_index((*mates[:s], x, *mates[s:]), c) for mates in itertools.product(range(c), repeat=size - 1)] for x in range(c)]
            for s in range(size)
        ]
    )


@functools.lru_cache(maxsize=16)
def _mate_indices(group_size: int, groups: int, c: int) -> tuple[Tensor, ...]:
    """Over a row's flat ``lam`` [groups * group_size * C], for slots in ``groups`` groups
    of ``group_size`` (a small table: one group; a table of two halves: two): per mate j,
    the index of the j-th other slot of the same group's state, at every entry of every
    slot's leave-one-out product [groups * group_size * C^(group_size - 1)] (slot-major,
    the mates' states first-slowest)."""
    mates: list[list[int]] = [[] for _ in range(group_size - 1)]
    for group in range(groups):
        for s in range(group_size):
            others = [group * group_size + u for u in range(group_size) if u != s]
            for states in itertools.product(range(c), repeat=group_size - 1):
                for j, (u, state) in enumerate(zip(others, states)):
                    mates[j].append(u * c + state)
    return tuple(torch.tensor(m, dtype=torch.long) for m in mates)


def _mates_product(flat: Tensor, mates: tuple[Tensor, ...], dim: int = 1) -> Tensor:
    """[B, slots * C^m] each slot's leave-one-out product of its m mates' ``lam``
    (:func:`_mate_indices`) from the rows' flat ``lam`` [B, slots * C] (``dim=0``: both
    transposed, the batch last)."""
    product = flat.index_select(dim, mates[0])
    for index in mates[1:]:
        product = product * flat.index_select(dim, index)
    return product


def table_value(table: Tensor, lam: Tensor) -> Tensor:
    """``S_T`` [B] of a joint ``table`` [C] * |T| (|T| >= 2) under ``lam`` [B, |T|, C]: the
    outer product of the first half's ``lam`` times the table, as a matrix between the
    halves, against the second half's outer product. What a value alone needs: about half of
    the slot sums' work (:func:`table_slot_sums`)."""
    batch, size, c = lam.shape
    half = size // 2
    between = table.reshape(c**half, c ** (size - half))
    return ((_outer(lam[:, :half]) @ between) * _outer(lam[:, half:])).sum(dim=1)


def table_mpe(log_max_table: Tensor, lam: Tensor) -> tuple[Tensor, Tensor]:
    """The thesis MPE of evidence ``lam`` [B, |T|, C] from a template's log max table
    [C] * |T|: its log value [B] and assignment [B, |T|]. The likelihoods depend on the
    places' states x alone, not on the sums' hidden variables y, so
    ``max_{x, y} P(x, y) prod_v lam_v(x_v) = max_x (max_y P(x, y)) prod_v lam_v(x_v)``: a
    maximum over the table plus each row's log-likelihoods, where the SPN's max-product pass
    and decoding cost their many operations whatever the batch. Ties go to the lowest
    assignment, first slot most significant.

    The maximum is taken in two halves: for every state of the first half's slots the best
    of the second half's (the table, as a matrix between the halves, plus the second half's
    log-likelihoods), then the best of those plus the first half's. The same maximum and
    ties, without summing every slot's log-likelihood into a [B, C^|T|] table first. Six
    slots, 4 classes, one thread, in a slow hour (2026-12-24): 0.22 / 0.70 / 1.5 / 3.2 / 6.5 /
    13 ms at 10 / 50 / 100 / 250 / 500 / 1,000 rows against 0.26 / 0.95 / 2.4 / 5.7 / 21 / 45
    ms in one table (0.14 against 0.12 ms on one row). Against the default model's SPN pass
    1.85 / 3.3 / 11 ms at 256 / 512 / 1,024 rows against 1.90 / 4.1 / 8.8 ms: hence
    ``MPE_TABLE_ENTRIES`` (2^21; it was 2^20 for the one-table form, 2^18 before that)."""
    batch, size, c = lam.shape
    half = size // 2
    log_lam = lam.log()
    first, second = _outer(log_lam[:, :half], torch.add), _outer(log_lam[:, half:], torch.add)
    between = log_max_table.reshape(1, c**half, c ** (size - half))
    inner, best_second = (between + second[:, None, :]).max(dim=2)  # [B, C^half]
    log_value, best_first = (inner + first).max(dim=1)
    best = best_first * c ** (size - half) + best_second.gather(1, best_first[:, None])[:, 0]
    powers = c ** torch.arange(size - 1, -1, -1, device=lam.device)
    return log_value, (best[:, None] // powers) % c


def _split_slot_sums(table: Tensor, lam: Tensor) -> Tensor:
    """Slot sums [B, |T|, C] of the joint ``table`` [C] * |T| under ``lam`` [B, |T|, C]
    (|T| >= 2), contracted as two halves: the outer product of one half's ``lam`` times the
    table, as a matrix between the halves, is each row's table over the other half, which
    that half's slots then sweep (:func:`_row_swept_slot_sums`)."""
    batch, size, c = lam.shape
    half = size // 2
    between = table.reshape(c**half, c ** (size - half))
    first, second = lam[:, :half], lam[:, half:]
    return torch.cat(
        [_row_swept_slot_sums(_outer(second) @ between.T, first), _row_swept_slot_sums(_outer(first) @ between, second)], dim=1
    )


def _leave_one_out_slot_sums(table: Tensor, lam: Tensor, between: Tensor | None = None) -> Tensor:
    """Slot sums [B, |T|, C] of the joint ``table`` [C] * |T| under ``lam`` [B, |T|, C] for
    a table of two equal halves (|T| even, >= 4). As in :func:`_split_slot_sums`, each
    half's outer product times the table gives each row a table over its other half; a
    slot's sums are then that table, laid out with the slot's state slowest, times the
    product of the slot's half-mates' ``lam`` (its leave-one-out product, which does not
    depend on the slot's own state). Each step is one operation for both halves and all
    slots: gathers of ``lam`` for the leave-one-out products, one gather and product for
    the halves' outer products, one batched product with the table (both halves), a gather
    that re-lays each half's table per slot, and a product summed over the mates, about 10
    in all where the split's per-row sweeps take some 50. ``between``: the table as the
    matrices between the halves (:func:`halves_matrices`), where already known.

    The batch runs along the last dimension throughout ([entries, B], ``lam`` transposed
    once): every gather then copies whole rows of B numbers, and the last step is an
    elementwise product and a sum instead of B x |T| tiny matrix products. Measured (one
    thread, 2026-12-24, best of three medians): six slots with 4 classes 45 / 63 / 86 / 170
    / 209 us at 50 / 100 / 150 / 400 / 512 rows against 55 / 84 / 117 / 261 / 325 us with the
    batch first (the form before), 0.64-0.81 of its time; likewise 0.66-0.74 with 5 or 10
    classes, 0.58-0.84 for four slots with 4 classes, 0.65 for eight slots with 3. On 1-10
    rows it is 5-18 us slower (1.15-1.56 times): BP's batches here are rarely that small.
    Past 2^21 rows x entries the temporaries of either form get slow to allocate (page
    faults: 1.7-2.9 ms at 768-1,024 rows of 4^6 entries against 0.60-0.77 ms split in
    halves, which needs fewer of them): hence ``HALVES_ENTRIES``."""
    batch, size, c = lam.shape
    half = size // 2
    first_state, first_mates, by_slot = _leave_one_out_plan(half, c)
    width = c ** (half - 1)
    flat = lam.reshape(batch, size * c).T.contiguous()  # [|T| * C, B]
    others = _mates_product(flat, _mate_indices(half, 2, c), dim=0)  # [|T| * C^(half-1), B]
    outer = (flat.index_select(0, first_state) * others.index_select(0, first_mates)).view(2, c**half, batch)
    # outer's halves come second half first, so that half h's table is row h of the product
    tables = torch.bmm(halves_matrices(table) if between is None else between, outer).view(2 * c**half, batch)
    per_slot = tables.index_select(0, by_slot).view(size, c, width, batch)
    return (per_slot * others.view(size, 1, width, batch)).sum(dim=2).permute(2, 0, 1).contiguous()


def halves_matrices(table: Tensor) -> Tensor:
    """[2, C^h, C^h] a table of two equal halves of h slots as the matrix from the second
    half's states to the first's, and its transpose: what :func:`_leave_one_out_slot_sums`
    multiplies the halves' outer products by (precomputed once per factor)."""
    c, half = table.shape[0], table.dim() // 2
    between = table.reshape(c**half, c**half)
    return torch.stack([between, between.T]).contiguous()


@functools.lru_cache(maxsize=16)
def _leave_one_out_plan(half: int, c: int) -> tuple[Tensor, Tensor, Tensor]:
    """For :func:`_leave_one_out_slot_sums`: at each entry of each half's outer product
    [2 * C^half] (the second half's first), the index of its first slot's state in a row's
    flat ``lam`` [|T| * C] and of the entry of that slot's leave-one-out product
    (:func:`_mate_indices`); and, into the halves' tables [2 * C^half], for every slot the
    entries with the slot's state slowest and its mates' after it [|T| * C^half]."""
    width = c ** (half - 1)
    layout = _slot_layout(half, c).flatten()
    by_slot = torch.cat([layout, layout + c**half])  # the first half's table, then the second's
    first_state, first_mates = [], []
    for h in (1, 0):
        for entry in itertools.product(range(c), repeat=half):
            first_state.append(h * half * c + entry[0])
            first_mates.append(h * half * width + _entry_index(entry[1:], c))
    return torch.tensor(first_state), torch.tensor(first_mates), by_slot


def _entry_index(states: Sequence[int], c: int) -> int:
    """The flat index of ``states`` in a table [C] * len(states), first slot slowest."""
    index = 0
    for state in states:
        index = index * c + state
    return index


def _outer(lam: Tensor, combine: Callable[[Tensor, Tensor], Tensor] = torch.mul) -> Tensor:
    """[B, C^k] the outer product of each row's ``lam`` [B, k, C], first slot slowest (with
    ``combine=torch.add``: the outer sum, of log-likelihoods)."""
    batch, k, _ = lam.shape
    product = lam[:, 0]
    for j in range(1, k):
        product = combine(product[:, :, None], lam[:, j, None, :]).reshape(batch, -1)
    return product


def _row_swept_slot_sums(tables: Tensor, lam: Tensor) -> Tensor:
    """Slot sums [B, k, C] of a table per row, ``tables`` [B, C^k], under ``lam`` [B, k, C]:
    the sweep of :func:`_swept_slot_sums` with each row's own table."""
    batch, k, c = lam.shape
    if k == 1:
        return tables[:, None, :]
    rows = tables.view(batch, c ** (k - 1), c)
    return _sweep(lam, torch.bmm(rows, lam[:, k - 1, :, None])[..., 0], lambda adjoint: torch.bmm(adjoint[:, None, :], rows)[:, 0])


def _swept_slot_sums(table: Tensor, lam: Tensor) -> Tensor:
    """Slot sums [B, |T|, C] of the joint ``table`` [C] * |T| under ``lam`` [B, |T|, C]
    (:func:`_sweep`, the table shared by every row)."""
    batch, size, c = lam.shape
    flat = table.reshape(c ** (size - 1), c)
    return _sweep(lam, lam[:, size - 1] @ flat.T, lambda adjoint: adjoint @ flat)


def _sweep(lam: Tensor, last_summed: Tensor, closed: Callable[[Tensor], Tensor]) -> Tensor:
    """Slot sums [B, k, C] of a table under ``lam`` [B, k, C] (k >= 2), given the table with
    its last slot summed out, ``last_summed`` [B, C^(k-1)], and ``closed``, the table
    contracted with an adjoint [B, C^(k-1)] over its first k - 1 slots. The table is
    contracted with the slots from the last one down (``suffix[j]`` [B, C^j]: slots j ..
    k-1 summed out), then an adjoint carried up from the first slot, so that slot j's sum
    is its prefix's adjoint against ``suffix[j + 1]``. Every step is a batched matrix-vector
    product over rows laid out contiguously: summing a short last axis of a strided view
    instead took twice as long for six slots."""
    batch, k, c = lam.shape
    suffix: list[Tensor] = [last_summed] * k  # suffix[j] for j >= 1; [k - 1] is given
    for j in range(k - 2, 0, -1):
        suffix[j] = torch.bmm(suffix[j + 1].view(batch, c**j, c), lam[:, j, :, None])[..., 0]
    sums = [suffix[1]]
    adjoint = lam[:, 0]
    for j in range(1, k - 1):
        sums.append(torch.bmm(adjoint[:, None, :], suffix[j + 1].view(batch, c**j, c))[:, 0])
        adjoint = (adjoint[:, :, None] * lam[:, j, None, :]).reshape(batch, c ** (j + 1))
    sums.append(closed(adjoint))
    return torch.stack(sums, dim=1)
