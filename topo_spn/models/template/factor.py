"""A template SPN as a factor of map-wide BP: its slot marginals and its slot sums.

Loopy BP (:mod:`topo_spn.models.template.map_beliefs`) asks every factor, many times per query, for
``dS_T/dlam_s(c)``: the template's probability mass with slot s in state c, every other
slot weighted by its incoming message. The template SPN gives all slots at once in one
upward and backward pass. For a small template the same numbers come from its joint table
(``C ** |T|`` entries, tabulated once from the SPN, so exactly the same distribution):
a pair's slot sums are two matrix products and a three-place path's three contractions,
a handful of operations instead of an SPN pass's dozens. A contraction per slot costs the
whole table per row, so only templates of at most three places are tabulated. Measured
(random template SPNs, ``max(5, C)`` sums, one thread, 500 / 20,000 rows): a pair with
5 classes 0.12 / 0.87 ms as a table against 0.78 / 4.3 ms as SPN passes, a three with 10
classes 0.37 / 19 ms against 1.7 / 55 ms; but four places with 5 classes 49 ms against
24 ms and five with 4 classes 119 ms against 59 ms at 20,000 rows (docs/design.md,
"Map-wide beliefs").

A larger template whose table is small enough is tabulated too, but its table serves only
small batches: a growing map's warm BP updates few occurrences at a time, and there an SPN
pass costs its fixed overhead whatever the rows. For those the slot sums are one contraction
down the slots and one back up (reverse mode, every slot in one sweep). Measured for six
slots and 4 classes (one thread, the default model's template): 0.34 / 0.64 / 1.11 / 2.04 /
3.84 ms at 16 / 64 / 128 / 256 / 512 rows against 1.20 / 1.46 / 1.73 / 2.22 / 3.34 ms as
SPN passes. Hence the ``SMALL_BATCH_ENTRIES`` bound on rows x table entries (256 rows there).

The same sweep also beats the per-slot contractions of a pair's or a three's table while a
batch is small: ``torch.einsum`` costs its setup per call. Measured (4 classes, one thread):
a three at 5 / 500 / 4,000 / 10,000 rows 0.12 / 0.22 / 1.01 / 2.34 ms swept against 0.30 /
0.41 / 0.98 / 2.09 ms as einsums; a pair 0.02 / 0.04 / 0.27 / 0.62 ms against 0.07 / 0.16 /
0.38 / 0.73 ms. Hence ``SWEPT_ENTRIES``, where the two cross for a three.
"""

from __future__ import annotations

import itertools
import string
from dataclasses import dataclass

import torch
from torch import Tensor

from topo_spn.spn.model import SPN, LogWeights

TABLE_SLOTS = 3  # templates of at most this many places always use their table ...
TABLE_ENTRIES = 2**15  # ... which any template gets when its joint has at most this many states (memory)
SMALL_BATCH_ENTRIES = 2**20  # a larger template's table serves batches of at most this many rows x entries
SWEPT_ENTRIES = 2**18  # a small template's table is swept (not contracted slot by slot) up to this many rows x entries


@dataclass(frozen=True)
class TemplateFactor:
    """One template's SPN and weights, its slot marginals ``log q_{T,s}`` [|T|, C] and, where
    it is small enough, its joint table [C] * |T| (``None``: slot sums come from SPN passes),
    used for every batch when ``table_always``, else for small batches only."""

    spn: SPN
    weights: LogWeights
    log_slot_marginals: Tensor
    table: Tensor | None
    table_always: bool = True

    @classmethod
    def of(cls, spn: SPN, weights: LogWeights | None = None, tabulate: bool | None = None) -> TemplateFactor:
        """The factor of ``spn`` (frozen ``weights`` by default), its table used for every
        batch if ``tabulate``, never if False; default: for at most ``TABLE_SLOTS`` places, and
        for small batches of larger templates, within ``TABLE_ENTRIES`` joint states."""
        weights = spn.frozen_log_weights() if weights is None else weights
        size, c = spn.num_vars, spn.num_states
        always = size <= TABLE_SLOTS if tabulate is None else tabulate
        table = None
        if c**size <= TABLE_ENTRIES if tabulate is None else tabulate:
            states = torch.tensor(list(itertools.product(range(c), repeat=size)))
            one_hot = torch.nn.functional.one_hot(states, c).to(spn.dtype)
            with torch.no_grad():
                table = spn.log_likelihood(one_hot, weights).exp().reshape((c,) * size)
        ones = torch.ones(1, size, c, dtype=spn.dtype)
        _, grad = spn.log_likelihood_and_grad(ones, weights)
        q = grad[0] / grad[0].sum(dim=1, keepdim=True)
        return cls(spn, weights, q.clamp_min(1e-30).log(), table, always)

    def slot_sums(self, lam: Tensor) -> Tensor:
        """``dS_T/dlam`` [B, |T|, C] for evidence ``lam`` [B, |T|, C]: entry (b, s, c) sums the
        joint over every assignment with slot s in state c, each weighted by the product of
        the other slots' ``lam`` (S_T is multilinear, so ``lam_s`` itself does not enter)."""
        if self.table is not None and lam.shape[1] >= 2:
            bound = SWEPT_ENTRIES if self.table_always else SMALL_BATCH_ENTRIES
            if lam.shape[0] * self.table.numel() <= bound:
                return _swept_slot_sums(self.table, lam)
        if self.table is None or not self.table_always:
            log_value, grad = self.spn.log_likelihood_and_grad(lam, self.weights)  # grad of log S_T
            return grad * log_value.exp()[:, None, None]
        size = lam.shape[1]
        letters = string.ascii_letters[:size]
        operands = [lam[:, t] for t in range(size)]
        sums = []
        for s in range(size):
            others = [t for t in range(size) if t != s]
            spec = f"{letters}," + ",".join(f"z{letters[t]}" for t in others) + f"->z{letters[s]}"
            sums.append(torch.einsum(spec, self.table, *(operands[t] for t in others)))
        return torch.stack(sums, dim=1)


def _swept_slot_sums(table: Tensor, lam: Tensor) -> Tensor:
    """Slot sums [B, |T|, C] of the joint ``table`` [C] * |T| under ``lam`` [B, |T|, C]: the
    table contracted with the slots from the last one down (``suffix[j]`` [B, C^j]: slots j ..
    |T|-1 summed out), then an adjoint carried up from the first slot, so that slot j's sum
    is its prefix's adjoint against ``suffix[j + 1]``. Every step is a batched matrix-vector
    product over rows laid out contiguously: summing a short last axis of a strided view
    instead took twice as long for six slots."""
    batch, size, c = lam.shape
    flat = table.reshape(c ** (size - 1), c)
    suffix: list[Tensor | None] = [None] * (size + 1)
    suffix[size - 1] = lam[:, size - 1] @ flat.T
    for j in range(size - 2, 0, -1):
        suffix[j] = torch.bmm(suffix[j + 1].view(batch, c**j, c), lam[:, j, :, None])[..., 0]
    sums = [suffix[1]]
    adjoint = lam[:, 0]
    for j in range(1, size - 1):
        sums.append(torch.bmm(adjoint[:, None, :], suffix[j + 1].view(batch, c**j, c))[:, 0])
        adjoint = (adjoint[:, :, None] * lam[:, j, None, :]).reshape(batch, c ** (j + 1))
    sums.append(adjoint @ flat)
    return torch.stack(sums, dim=1)
