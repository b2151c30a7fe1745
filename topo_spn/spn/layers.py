"""The two dense layer types of an SPN: input mixtures (+ factorised products) and sum layers.

Each layer reads and writes rows of the node bank ``[num_slots, batch]`` described in
:mod:`topo_spn.spn.layout`; batch is the last axis so that gathers copy contiguous rows.
Layers take their normalised log-weights as an argument rather than reading their own
parameters, so that callers can evaluate with detached weights (marginals), with weights
that are autograd leaves (soft EM's expected counts) or with the live parameters (Adam).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from topo_spn.spn.layout import ZERO, SumLayerSpec


def argmax(scores: Tensor, dim: int) -> Tensor:
    """First index of the maximum along ``dim`` (``max(dim).indices``: on the CPU it is several
    times faster than ``argmax`` over a non-innermost dimension)."""
    return scores.max(dim=dim).indices


def gumbel_argmax(log_scores: Tensor, dim: int, generator: torch.Generator | None) -> Tensor:
    """An index along ``dim`` drawn with probability proportional to ``exp(log_scores)``."""
    uniform = torch.rand(log_scores.shape, generator=generator, dtype=log_scores.dtype, device=log_scores.device)
    noise = -torch.log(-torch.log(uniform.clamp(torch.finfo(log_scores.dtype).tiny, 1.0 - 1e-7)))
    return argmax(log_scores + noise, dim)


# Input mixture i of every variable starts peaked on state i mod S (weight ~e^2 / (e^2 + S - 1)).
# Why: from near-uniform leaves, EM meets a saddle where the mixtures never tell rare states
# apart. On COLD pair occurrences (Freiburg, 5 classes) it merged small and large offices
# (P(1PO, 2PO) = .042 against an empirical .001) at any size from 5 to 12 mixtures; the
# peaked start reaches a training log-likelihood of -1.836 per row instead of -1.955 and
# separates them (docs/design.md, "Template SPNs").
PEAK_LOGIT = 2.0


def _init_logits(shape: tuple[int, ...], generator: torch.Generator) -> Tensor:
    return torch.randn(shape, generator=generator) * 0.5


class InputLayer(nn.Module):
    """``num_input_mixtures`` categorical distributions per variable, and the factorised regions.

    Input mixture ``i`` of variable ``v`` is the sum node ``sum_s w[v, i, s] * lam[v, s]`` over
    the state indicators, so with soft evidence it is the evidence's expected likelihood.
    """

    def __init__(
        self, num_vars: int, num_inputs: int, num_states: int, factor_index: Tensor, generator: torch.Generator
    ) -> None:
        super().__init__()
        logits = _init_logits((num_vars, num_inputs, num_states), generator)
        logits[:, torch.arange(num_inputs), torch.arange(num_inputs) % num_states] += PEAK_LOGIT
        self.logits = nn.Parameter(logits)
        self.register_buffer("factor_index", factor_index.clone(), persistent=False)

    def log_weights(self) -> Tensor:
        return torch.log_softmax(self.logits, dim=-1)

    def sum_product(self, lam: Tensor, log_weights: Tensor) -> Tensor:
        """Log input-mixture values ``[V * I, B]`` for evidence ``lam [B, V, S]``."""
        return self.linear(lam, log_weights.exp()).log().flatten(0, 1)

    @staticmethod
    def linear(lam: Tensor, weights: Tensor) -> Tensor:
        """Input-mixture values ``[V, I, B]`` (linear) for evidence ``lam [B, V, S]``."""
        return torch.bmm(weights, lam.permute(1, 2, 0))

    @staticmethod
    def backward(grad_values: Tensor, linear: Tensor, weights: Tensor) -> Tensor:
        """``d L / d lam`` ``[B, V, S]`` from ``d L / d log value`` ``[V, I, B]`` of the input
        mixtures, their ``linear`` values [V, I, B] and ``weights`` (linear) [V, I, S]."""
        ratio = torch.where(linear > 0, grad_values / linear, torch.zeros((), dtype=linear.dtype))
        return torch.bmm(weights.transpose(1, 2), ratio).permute(2, 0, 1)

    def factor_backward(self, grad_values: Tensor) -> Tensor:
        """``d L / d`` leaf rows ``[F * I * L, B]`` (``factor_index`` order) from the factorised
        products' ``[F * I, B]``: a product passes its gradient to every factor."""
        f, i, length = self.factor_index.shape
        return grad_values.view(f, i, 1, -1).expand(f, i, length, -1).flatten(0, 2)

    def max_product(self, log_lam: Tensor, log_weights: Tensor) -> tuple[Tensor, Tensor]:
        """``max_s log w[v, i, s] + log_lam[b, v, s]`` as ``[V * I, B]``, and the argmax states ``[V, I, B]``."""
        scores = log_weights[..., None] + log_lam.permute(1, 2, 0)[:, None]  # [V, I, S, B]
        values, states = scores.max(dim=2)
        return values.flatten(0, 1), states

    def factor_products(self, bank: Tensor) -> Tensor:
        """Log values ``[F * I, B]`` of the factorised regions, read from the leaf rows of ``bank``."""
        f, i, length = self.factor_index.shape
        gathered = bank.index_select(0, self.factor_index.flatten()).view(f, i, length, -1)
        return gathered.sum(dim=2).flatten(0, 1)

    def factor_children(self, selected: Tensor) -> Tensor:
        """Leaf slots ``[F, L, B]`` under factorised node ``selected[f, b]`` (padding: ``ZERO``)."""
        f, _, length = self.factor_index.shape
        index = selected[:, None, :].expand(f, length, selected.shape[-1])
        return self.factor_index.transpose(1, 2).gather(2, index)

    def sample_states(
        self, log_lam: Tensor, log_weights: Tensor, mixture: Tensor, generator: torch.Generator | None
    ) -> Tensor:
        """A state ``[V, B]`` per variable from ``w[v, mixture, :] * lam`` (its posterior at that leaf)."""
        num_vars, batch = mixture.shape
        chosen = log_weights.gather(1, mixture[:, :, None].expand(num_vars, batch, log_weights.shape[-1]))
        return gumbel_argmax(chosen + log_lam.transpose(0, 1), -1, generator)


class SumLayer(nn.Module):
    """All sum regions of one height: gather children, outer products, weighted sums."""

    def __init__(self, spec: SumLayerSpec, generator: torch.Generator) -> None:
        super().__init__()
        shape = (spec.num_regions, spec.num_sums, spec.num_columns)
        self.logits = nn.Parameter(_init_logits(shape, generator))
        self.register_buffer("child_index", spec.child_index.clone(), persistent=False)
        mask_bias = torch.zeros(spec.num_regions, 1, spec.num_columns)
        mask_bias.masked_fill_(~spec.valid[:, None, :], float("-inf"))
        self.register_buffer("mask_bias", mask_bias, persistent=False)
        powers = spec.width ** torch.arange(spec.arity - 1, -1, -1)
        self.register_buffer("powers", powers, persistent=False)

    def log_weights(self) -> Tensor:
        """Normalised log-weights ``[R, M, C]``; padded columns are ``-inf`` (weight 0)."""
        return torch.log_softmax(self.logits + self.mask_bias, dim=-1)

    def _children(self, bank: Tensor) -> Tensor:
        """Log values ``[R, D, K, n, B]`` of every child node of every partition."""
        return bank.index_select(0, self.child_index.flatten()).view(*self.child_index.shape, -1)

    def log_products(self, bank: Tensor) -> Tensor:
        """Log product values ``[R, C, B]``: outer sums of the children's node vectors."""
        children = self._children(bank)
        r, d, k, n, _ = children.shape
        out = children[:, :, 0]
        for child in range(1, k):
            out = out.unsqueeze(-2) + children[:, :, child].view((r, d) + (1,) * child + (n, -1))
        return out.reshape(r, d * n**k, -1)

    def sum_product(self, bank: Tensor, log_weights: Tensor) -> Tensor:
        """``log sum_c w[r, m, c] * product_c`` as ``[R * M, B]``."""
        products, region_shift = self.shifted_products(bank)
        return (torch.bmm(log_weights.exp(), products).log() + region_shift).flatten(0, 1)

    def shifted_products(self, bank: Tensor) -> tuple[Tensor, Tensor]:
        """Linear products ``[R, C, B]`` scaled by ``exp(-shift)`` and the log ``shift [R, 1, B]``.

        Products are formed in linear space from children shifted by their maxima (EinsumNetworks'
        trick), which touches the big ``[R, C, B]`` tensor once instead of four times; the
        shifts are detached because they cancel exactly, leaving gradients unchanged.
        """
        children = self._children(bank)
        r, d, k, n, _ = children.shape
        lowest = torch.finfo(children.dtype).min
        child_shift = children.detach().amax(dim=3, keepdim=True).clamp_min(lowest)  # [R, D, K, 1, B]
        scaled = (children - child_shift).exp()
        partition_shift = child_shift.sum(dim=2)  # [R, D, 1, B]
        region_shift = partition_shift.amax(dim=1, keepdim=True).clamp_min(lowest)  # [R, 1, 1, B]
        out = scaled[:, :, 0] * (partition_shift - region_shift).exp()
        for child in range(1, k):
            out = out.unsqueeze(-2) * scaled[:, :, child].view((r, d) + (1,) * child + (n, -1))
        return out.reshape(r, d * n**k, -1), region_shift[:, 0]

    def backward(self, grad_values: Tensor, products: Tensor, linear: Tensor, weights: Tensor) -> Tensor:
        """``d L / d log child`` ``[R * D * K * n, B]`` (rows in ``child_index`` order) from
        ``d L / d log value`` ``[R, M, B]`` of this layer's sum nodes, given the forward
        pass's shifted ``products`` [R, C, B], ``linear`` sums [R, M, B] and ``weights``
        (linear) [R, M, C].

        A sum passes to product c the share ``w_c p_c / value`` of its gradient; a product
        passes all it gets to each child (log product = sum of log children), so child k's
        node j collects the flow of every column that picks it."""
        r, d, k, n = self.child_index.shape
        ratio = torch.where(linear > 0, grad_values / linear, torch.zeros((), dtype=linear.dtype))
        flow = torch.bmm(weights.transpose(1, 2), ratio) * products  # [R, C, B]
        flow = flow.view((r, d) + (n,) * k + (-1,))
        if k == 1:
            return flow.flatten(0, 2)
        per_child = [flow.sum(dim=tuple(2 + other for other in range(k) if other != child)) for child in range(k)]
        return torch.stack(per_child, dim=2).flatten(0, 3)

    def max_product(self, bank: Tensor, log_weights: Tensor) -> tuple[Tensor, Tensor]:
        """``max_c log w[r, m, c] + log product_c`` as ``[R * M, B]``, and the log products ``[R, C, B]``.

        One sum node at a time, so memory stays at ``[R, C, B]``; only values are reduced
        here (``amax`` is several times faster than an argmax), the argmax is taken in
        :meth:`scores` for the one node per region that backtracking reaches.
        """
        products = self.log_products(bank)
        values = [(log_weights[:, m, :, None] + products).amax(dim=1) for m in range(log_weights.shape[1])]
        return torch.stack(values, dim=1).flatten(0, 1), products

    def scores(self, products: Tensor, log_weights: Tensor, node: Tensor) -> Tensor:
        """``log w[r, node[r, b], c] + products[r, c, b]`` ``[R, C, B]``: the terms of sum node ``node``."""
        r, c, batch = products.shape
        return log_weights.transpose(1, 2).gather(2, node[:, None, :].expand(r, c, batch)) + products

    def child_slots(self, column: Tensor, active: Tensor) -> Tensor:
        """Bank slots ``[R * K, B]`` of the factors of product ``column [R, B]`` (inactive: ``ZERO``)."""
        r, d, k, n = self.child_index.shape
        partition = column // n**k
        nodes = (column % n**k)[:, None, :] // self.powers[None, :, None] % n  # [R, K, B]
        region = torch.arange(r, device=column.device)[:, None, None]
        child = torch.arange(k, device=column.device)[None, :, None]
        position = ((region * d + partition[:, None, :]) * k + child) * n + nodes
        slots = self.child_index.flatten()[position]
        return torch.where(active[:, None, :], slots, ZERO).flatten(0, 1)
