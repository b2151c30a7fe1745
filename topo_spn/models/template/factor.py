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
"""

from __future__ import annotations

import itertools
import string
from dataclasses import dataclass

import torch
from torch import Tensor

from topo_spn.spn.model import SPN, LogWeights

TABLE_SLOTS = 3  # templates of at most this many places are tabulated ...
TABLE_ENTRIES = 2**15  # ... when their joint has at most this many states (memory)


@dataclass(frozen=True)
class TemplateFactor:
    """One template's SPN and weights, its slot marginals ``log q_{T,s}`` [|T|, C] and, for a
    small template, its joint table [C] * |T| (``None``: slot sums come from SPN passes)."""

    spn: SPN
    weights: LogWeights
    log_slot_marginals: Tensor
    table: Tensor | None

    @classmethod
    def of(cls, spn: SPN, weights: LogWeights | None = None, tabulate: bool | None = None) -> TemplateFactor:
        """The factor of ``spn`` (frozen ``weights`` by default), tabulated if ``tabulate``
        (default: for at most ``TABLE_SLOTS`` places and ``TABLE_ENTRIES`` joint states)."""
        weights = spn.frozen_log_weights() if weights is None else weights
        size, c = spn.num_vars, spn.num_states
        if tabulate is None:
            tabulate = size <= TABLE_SLOTS and c**size <= TABLE_ENTRIES
        table = None
        if tabulate:
            states = torch.tensor(list(itertools.product(range(c), repeat=size)))
            one_hot = torch.nn.functional.one_hot(states, c).to(spn.dtype)
            with torch.no_grad():
                table = spn.log_likelihood(one_hot, weights).exp().reshape((c,) * size)
        ones = torch.ones(1, size, c, dtype=spn.dtype)
        _, grad = spn.log_likelihood_and_grad(ones, weights)
        q = grad[0] / grad[0].sum(dim=1, keepdim=True)
        return cls(spn, weights, q.clamp_min(1e-30).log(), table)

    def slot_sums(self, lam: Tensor) -> Tensor:
        """``dS_T/dlam`` [B, |T|, C] for evidence ``lam`` [B, |T|, C]: entry (b, s, c) sums the
        joint over every assignment with slot s in state c, each weighted by the product of
        the other slots' ``lam`` (S_T is multilinear, so ``lam_s`` itself does not enter)."""
        if self.table is None:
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
