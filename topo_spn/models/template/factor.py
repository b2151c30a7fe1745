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
"""

from __future__ import annotations

import functools
import itertools
import string
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from topo_spn.spn.model import SPN, LogWeights

TABLE_ENTRIES = 2**15  # a template is tabulated when its joint has at most this many states (memory)
TABLE_SLOTS = 3  # a table of at most this many slots is swept, then contracted slot by slot ...
SWEPT_ENTRIES = 2**18  # ... past this many rows x entries
SMALL_BATCH_ENTRIES = 2**15  # a larger table is swept up to this many rows x entries, split in halves beyond ...
HALVES_ENTRIES = 2**20  # ... except that a table of two equal halves is read by leave-one-out products up to here
MPE_TABLE_ENTRIES = 2**20  # the MPE of up to this many rows x entries is read from the log max table (table_mpe)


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
        return cls(spn, weights, q.log(), 1 / q, table, log_max_table)

    def slot_sums(self, lam: Tensor) -> Tensor:
        """``dS_T/dlam`` [B, |T|, C] for evidence ``lam`` [B, |T|, C]: entry (b, s, c) sums the
        joint over every assignment with slot s in state c, each weighted by the product of
        the other slots' ``lam`` (S_T is multilinear, so ``lam_s`` itself does not enter)."""
        if self.table is None or lam.shape[1] == 1:
            log_value, grad = self.spn.log_likelihood_and_grad(lam, self.weights)  # grad of log S_T
            return grad * log_value.exp()[:, None, None]
        return table_slot_sums(self.table, lam)


def table_slot_sums(table: Tensor, lam: Tensor) -> Tensor:
    """Slot sums [B, |T|, C] (see :meth:`TemplateFactor.slot_sums`) of a joint ``table``
    [C] * |T| (|T| >= 2) under ``lam`` [B, |T|, C], by the cheapest contraction for the
    table's slots and the batch (see the module docstring)."""
    size = lam.shape[1]
    entries = lam.shape[0] * table.numel()
    if size > TABLE_SLOTS:
        if size % 2 == 0 and entries <= HALVES_ENTRIES:
            return _leave_one_out_slot_sums(table, lam)
        return _swept_slot_sums(table, lam) if entries <= SMALL_BATCH_ENTRIES else _split_slot_sums(table, lam)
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
    and decoding cost their many operations whatever the batch (six slots, 4 classes, one
    thread: 0.19 against 2.0 ms on 2 rows, 0.81 / 1.21 / 2.05 against 1.05 / 1.43 / 2.18 ms
    on 100 / 150 / 250 rows; the SPN is cheaper from about 256 rows, 2.7 against 3.6 ms on
    400, hence ``MPE_TABLE_ENTRIES``; it was 2^18 until 2026-12-24, from an older measurement
    of 100 rows). Ties go to the lowest assignment, first slot most significant."""
    batch, size, c = lam.shape
    log_lam = lam.log()
    total = log_lam[:, 0]
    for j in range(1, size):
        total = (total[:, :, None] + log_lam[:, j, None, :]).reshape(batch, -1)
    log_value, best = (total + log_max_table.reshape(1, -1)).max(dim=1)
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


def _leave_one_out_slot_sums(table: Tensor, lam: Tensor) -> Tensor:
    """Slot sums [B, |T|, C] of the joint ``table`` [C] * |T| under ``lam`` [B, |T|, C] for
    a table of two equal halves (|T| even, >= 4). As in :func:`_split_slot_sums`, each
    half's outer product times the table gives each row a table over the other half; a
    slot's sums are then that table times the product of its half's *other* slots, summed
    by the slot's own state. Both halves go through each step together, and every step is
    one operation on [B, 2, ...]: about 10 in all, where the split's per-row sweeps take
    some 50 (six slots, 4 classes, one thread: 0.03 / 0.04 / 0.07 / 0.16 ms at 1 / 8 / 50 /
    150 rows against 0.09 / 0.09 / 0.13 / 0.20 ms split, and the sweep's 0.07 / 0.10 / 0.29
    / 0.75 ms). Its last product is |T| times wider than the split's table, so from about
    ``HALVES_ENTRIES`` rows x entries on the split wins (the two even at 400-500 rows of six
    slots, 3.5 against 0.82 ms at 1,000; even at 2^20 with 5 or 10 classes too)."""
    batch, size, c = lam.shape
    half = size // 2
    gather, select = _leave_one_out_plan(half, c, lam.dtype)
    at = lam.reshape(batch, size * c).index_select(1, gather).view(batch, 2, half, c**half)  # each slot's lam at each entry of its half
    slots = [at[:, :, t] for t in range(half)]
    before, after = slots[:1], slots[-1:]  # products of the first / last t + 1 slots
    for t in range(1, half - 1):
        before.append(before[-1] * slots[t])
        after.append(after[-1] * slots[half - 1 - t])
    others = torch.stack([after[-1]] + [before[t - 1] * after[half - 2 - t] for t in range(1, half - 1)] + [before[-1]], dim=2)
    outer = others[:, :, 0] * slots[0]  # [B, 2, C^half] each half's outer product
    between = table.reshape(c**half, c**half)
    tables = torch.stack([outer[:, 1] @ between.T, outer[:, 0] @ between], dim=1)  # each half's table, the other half contracted
    return ((tables[:, :, None] * others).view(batch, size * c**half) @ select).view(batch, size, c)


@functools.lru_cache(maxsize=16)
def _leave_one_out_plan(half: int, c: int, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """For :func:`_leave_one_out_slot_sums`: the index [2 * half * C^half] into a row's flat
    ``lam`` [|T| * C] of each slot's state at each entry of its half's table (first slot
    slowest), and the [2 * half * C^half, |T| * C] 0/1 matrix that sums each slot's entries
    by that state (the same index, as columns)."""
    states = torch.tensor(list(itertools.product(range(c), repeat=half)), dtype=torch.long)  # [C^half, half]
    gather = (torch.arange(2 * half).view(2, half, 1) * c + states.T[None]).flatten()
    select = torch.zeros(gather.numel(), 2 * half * c, dtype=dtype)
    select[torch.arange(gather.numel()), gather] = 1
    return gather, select


def _outer(lam: Tensor) -> Tensor:
    """[B, C^k] the outer product of each row's ``lam`` [B, k, C], first slot slowest."""
    batch, k, _ = lam.shape
    product = lam[:, 0]
    for j in range(1, k):
        product = (product[:, :, None] * lam[:, j, None, :]).reshape(batch, -1)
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
