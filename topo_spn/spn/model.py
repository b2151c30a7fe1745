"""The SPN module: exact log-likelihoods, marginals, MPE, conditionals and sampling.

Every query is batched over the first axis of the evidence ``lam [B, V, S]`` (see
:mod:`topo_spn.spn.evidence`).  Weight sharing needs nothing more: to evaluate one SPN on many
variable tuples of a bigger model (the template method's occurrences), gather the tuples'
evidence into the batch axis, ``lam_big[index]`` with ``index [occurrences, V]`` giving
``[occurrences, V, S]``, and call :meth:`SPN.log_likelihood` on it; it is differentiable with
respect to ``lam``, so summing the occurrences' log values and back-propagating to ``lam_big``
yields the big model's marginals.

Two kinds of "most probable" exist and this module returns only the first:
:meth:`SPN.mpe` is the thesis' MPE, the argmax over the variables *and* the sums' hidden
variables (max-product upward pass, backtracking down).  It is not the marginal MAP
``argmax_x P(x | e)``, which an RAT-SPN (not deterministic) does not give in one pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from topo_spn.spn.evidence import check_evidence, unknown_evidence
from topo_spn.spn.layers import InputLayer, SumLayer, argmax, gumbel_argmax
from topo_spn.spn.layout import ZERO, Layout, compile_layout
from topo_spn.spn.structure import RegionGraph, SPNConfig, generate_region_graph


@dataclass(frozen=True)
class LogWeights:
    """Normalised log-weights: input mixtures ``[V, I, S]`` and one ``[R, M, C]`` per sum layer."""

    inputs: Tensor
    sums: tuple[Tensor, ...]

    def tensors(self) -> tuple[Tensor, ...]:
        return (self.inputs, *self.sums)


@dataclass(frozen=True)
class MPEResult:
    """A full assignment ``[B, V]`` (observed variables keep their state) and ``log max-product S``."""

    assignment: Tensor
    log_value: Tensor


@dataclass(frozen=True)
class LayerTrace:
    """The induced trees' choices in one sum layer: for each region and row, whether the tree
    reaches it (``active``), which sum node (``node``) and which product column (``column``)."""

    active: Tensor  # bool [R, B]
    node: Tensor  # long [R, B]
    column: Tensor  # long [R, B]


@dataclass(frozen=True)
class Trace:
    """One induced tree per row: sum-layer choices bottom-up, input mixture and state per variable."""

    layers: tuple[LayerTrace, ...]
    mixture: Tensor  # long [V, B]
    states: Tensor  # long [V, B]


PASS_BYTES = 2**22  # evidence rows per upward + backward pass: about this many bytes of products

ColumnChooser = Callable[[int, Tensor], Tensor]
"""``(sum layer index, reached node [R, B]) -> product column [R, B]``."""
StateChooser = Callable[[Tensor], Tensor]
"""``(reached input mixture [V, B]) -> state [V, B]``."""


@dataclass(frozen=True)
class _MaxUpward:
    """A max-product pass: node values, each layer's products, each input mixture's best state."""

    bank: Tensor  # [num_slots, B]
    products: tuple[Tensor, ...]  # per sum layer, log products [R, C, B]
    states: Tensor  # per input mixture, its argmax state [V, I, B]


def _selected(reached: Tensor) -> Tensor:
    """Index along dim 1 of the (at most one) reached node; 0 where none is reached."""
    index = torch.arange(reached.shape[1], device=reached.device)[None, :, None]
    return (reached * index).sum(dim=1)


class SPN(nn.Module):
    """A random-decomposition SPN over ``num_vars`` categorical variables of ``num_states`` states.

    Parameters are unnormalised logits (input mixtures ``[V, I, S]``, each sum layer
    ``[R, M, C]``) normalised by a softmax, so ``S(ones) = 1`` and values are probabilities.
    Use ``.double()`` for float64 and ``.to(device)`` as for any module.
    """

    def __init__(self, config: SPNConfig) -> None:
        super().__init__()
        self.config = config
        self.region_graph: RegionGraph = generate_region_graph(config)
        self.layout: Layout = compile_layout(self.region_graph, config.num_input_mixtures, config.num_sums)
        generator = torch.Generator().manual_seed(config.seed)
        self.inputs = InputLayer(
            config.num_vars, config.num_input_mixtures, config.num_states, self.layout.factor_index, generator
        )
        self.sums = nn.ModuleList(SumLayer(spec, generator) for spec in self.layout.layers)

    @property
    def num_vars(self) -> int:
        return self.config.num_vars

    @property
    def num_states(self) -> int:
        return self.config.num_states

    @property
    def dtype(self) -> torch.dtype:
        return self.inputs.logits.dtype

    @property
    def device(self) -> torch.device:
        return self.inputs.logits.device

    def logits(self) -> tuple[nn.Parameter, ...]:
        """The parameters, in the order of :meth:`LogWeights.tensors`."""
        return (self.inputs.logits, *(layer.logits for layer in self.sums))

    def log_weights(self) -> LogWeights:
        """The current normalised log-weights (differentiable with respect to the logits)."""
        return LogWeights(self.inputs.log_weights(), tuple(layer.log_weights() for layer in self.sums))

    def frozen_log_weights(self) -> LogWeights:
        """The normalised log-weights as constants: a trained model passes them to every query
        (``weights=``), which then neither recomputes the softmaxes nor tracks parameters."""
        with torch.no_grad():
            weights = self.log_weights()
        return LogWeights(weights.inputs.detach(), tuple(w.detach() for w in weights.sums))

    def check_evidence(self, lam: Tensor) -> None:
        """Raise ``ValueError``/``TypeError`` unless ``lam`` is valid ``[B, V, S]`` evidence."""
        check_evidence(lam, self.num_vars, self.num_states, self.dtype)

    # ----------------------------------------------------------------- upward passes
    def _leaf_bank(self, leaves: Tensor) -> Tensor:
        """Constants, input mixtures and factorised products: the bank below the sum layers."""
        batch = leaves.shape[-1]
        constants = torch.tensor([0.0, float("-inf")], dtype=leaves.dtype, device=leaves.device)
        bank = torch.cat((constants[:, None].expand(2, batch), leaves))
        if self.layout.factor_region_ids:
            bank = torch.cat((bank, self.inputs.factor_products(bank)))
        return bank

    def _sum_bank(self, lam: Tensor, weights: LogWeights) -> Tensor:
        """Sum-product pass: log values of all nodes ``[num_slots, B]``; the root is last."""
        bank = self._leaf_bank(self.inputs.sum_product(lam, weights.inputs))
        for layer, log_weights in zip(self.sums, weights.sums):
            bank = torch.cat((bank, layer.sum_product(bank, log_weights)))
        return bank

    def _max_upward(self, lam: Tensor, weights: LogWeights) -> _MaxUpward:
        leaves, states = self.inputs.max_product(lam.log(), weights.inputs)
        bank = self._leaf_bank(leaves)
        products = []
        for layer, log_weights in zip(self.sums, weights.sums):
            values, layer_products = layer.max_product(bank, log_weights)
            bank = torch.cat((bank, values))
            products.append(layer_products)
        return _MaxUpward(bank, tuple(products), states)

    def log_likelihood(self, lam: Tensor, weights: LogWeights | None = None) -> Tensor:
        """``log S(lam)`` per row ``[B]``: the log-probability of the (soft) evidence.

        Differentiable with respect to ``lam`` and to the parameters, or to ``weights`` when
        given (e.g. autograd leaves, whose gradients are soft EM's expected counts).
        """
        self.check_evidence(lam)
        return self._sum_bank(lam, self.log_weights() if weights is None else weights)[-1]

    def forward(self, lam: Tensor) -> Tensor:
        """Same as :meth:`log_likelihood`."""
        return self.log_likelihood(lam)

    def marginals(self, lam: Tensor, weights: LogWeights | None = None) -> Tensor:
        """All posterior marginals ``P(X_v = s | e)`` ``[B, V, S]``: one upward and one backward pass.

        ``S`` is multilinear in ``lam``, so ``P(X_v = s | e) = lam_vs * dS/dlam_vs / S``
        (Darwiche), i.e. ``lam * grad(log S, lam)``.  Observed variables come out one-hot and
        soft evidence acts as likelihoods.  The result carries no gradient; callers that need
        one differentiate :meth:`log_likelihood` themselves. ``weights``: precomputed
        log-weights (see :meth:`log_likelihood`).
        """
        _, grad = self.log_likelihood_and_grad(lam, weights)
        return lam.detach() * grad

    def log_likelihood_and_grad(self, lam: Tensor, weights: LogWeights | None = None) -> tuple[Tensor, Tensor]:
        """``log S(lam)`` ``[B]`` and its gradient with respect to ``lam`` ``[B, V, S]``, both
        without a graph: the one upward + backward pass behind all marginals (also of bigger
        models built from this SPN). Works inside ``torch.inference_mode`` too."""
        self.check_evidence(lam)
        with torch.inference_mode(False):
            if weights is None:
                with torch.no_grad():
                    weights = self.log_weights()
            weights = LogWeights(weights.inputs.detach(), tuple(w.detach() for w in weights.sums))
            with torch.no_grad():
                passes = [self._upward_downward(chunk, weights) for chunk in lam.detach().split(self.rows_per_pass)]
        if len(passes) == 1:
            return passes[0]
        return torch.cat([value for value, _ in passes]), torch.cat([grad for _, grad in passes])

    def _upward_downward(self, lam: Tensor, weights: LogWeights) -> tuple[Tensor, Tensor]:
        """``log S`` [B] and ``d log S / d lam`` [B, V, S]: the upward pass keeping each
        layer's linear values, then the derivative top-down (the backward pass written
        out: on a 6-variable template SPN with 473 rows, autograd's took 1.7 times the
        upward pass, this one about as long as it)."""
        input_weights = weights.inputs.exp()
        leaves = self.inputs.linear(lam, input_weights)  # [V, I, B]
        bank = self._leaf_bank(leaves.log().flatten(0, 1))
        saved = []
        for layer, log_weights in zip(self.sums, weights.sums):
            layer_weights = log_weights.exp()
            products, shift = layer.shifted_products(bank)
            linear = torch.bmm(layer_weights, products)
            saved.append((products, linear, layer_weights))
            bank = torch.cat((bank, (linear.log() + shift).flatten(0, 1)))
        grad = torch.zeros_like(bank)
        grad[-1] = 1.0
        for layer, spec, (products, linear, layer_weights) in reversed(list(zip(self.sums, self.layout.layers, saved))):
            rows = grad[spec.offset : spec.offset + spec.num_regions * spec.num_sums]
            flows = layer.backward(rows.view(spec.num_regions, spec.num_sums, -1), products, linear, layer_weights)
            grad.index_add_(0, layer.child_index.flatten(), flows)
        if self.layout.factor_region_ids:
            start = self.layout.factor_offset
            rows = grad[start : start + len(self.layout.factor_region_ids) * self.config.num_input_mixtures]
            grad.index_add_(0, self.inputs.factor_index.flatten(), self.inputs.factor_backward(rows))
        start = self.layout.leaf_offset
        leaf_grad = grad[start : start + leaves.shape[0] * leaves.shape[1]].view(leaves.shape)
        return bank[-1], self.inputs.backward(leaf_grad, leaves, input_weights)

    @property
    def rows_per_pass(self) -> int:
        """Rows of evidence evaluated together by :meth:`log_likelihood_and_grad`.

        Why: the passes are memory-bound (outer products of child vectors, their exps and
        their gradients, each a tensor per row of the bank's size). Past a few MB per pass
        they leave the cache: a 6-variable template SPN on 30,000 rows took 500 ms in one
        pass and 180 ms in chunks of 1,024 (one thread), while small SPNs are fastest in
        large chunks, where the per-operation overhead is spread over more rows."""
        floats_per_row = self.layout.num_slots + max(
            (spec.num_regions * spec.num_columns for spec in self.layout.layers), default=0
        )
        return max(256, PASS_BYTES // (4 * floats_per_row))

    def conditional_log_prob(self, query: Tensor, evidence: Tensor) -> Tensor:
        """``log P(q | e) = log S(q * e) - log S(e)`` per row, for query and evidence ``[B, V, S]``.

        With ``q`` one-hot on the queried variables and ones elsewhere, ``exp`` of the result is
        the probability of those states given the evidence (``-inf`` where they contradict it).
        Differentiable like :meth:`log_likelihood`.
        """
        self.check_evidence(query)
        self.check_evidence(evidence)
        if query.shape != evidence.shape:
            raise ValueError(f"query {tuple(query.shape)} and evidence {tuple(evidence.shape)} must have equal shapes")
        both = self._sum_bank(torch.cat((query * evidence, evidence)), self.log_weights())[-1]
        return both[: query.shape[0]] - both[query.shape[0] :]

    # --------------------------------------------------------- top-down (MPE, sampling)
    def _decode(self, batch: int, choose_column: ColumnChooser, choose_states: StateChooser) -> Trace:
        """Backtrack from the root: each reached sum node picks one product column
        (``choose_column``), a product reaches all its children, and each variable's reached
        input mixture picks a state (``choose_states``).  Decomposability makes every reached
        set an induced tree, so each variable's input mixtures are reached exactly once."""
        reached = torch.zeros(self.layout.num_slots, batch, dtype=torch.bool, device=self.device)
        reached[self.layout.root_slot] = True
        traces = []
        for index in range(len(self.sums) - 1, -1, -1):
            layer, spec = self.sums[index], self.layout.layers[index]
            nodes = reached[spec.offset : spec.offset + spec.num_regions * spec.num_sums]
            nodes = nodes.view(spec.num_regions, spec.num_sums, batch)
            active, node = nodes.any(dim=1), _selected(nodes)
            column = choose_column(index, node)
            reached.scatter_(0, layer.child_slots(column, active), True)
            traces.append(LayerTrace(active, node, column))
        num_inputs = self.config.num_input_mixtures
        if self.layout.factor_region_ids:
            offset = self.layout.factor_offset
            nodes = reached[offset : offset + len(self.layout.factor_region_ids) * num_inputs]
            nodes = nodes.view(-1, num_inputs, batch)
            children = torch.where(nodes.any(dim=1)[:, None, :], self.inputs.factor_children(_selected(nodes)), ZERO)
            reached.scatter_(0, children.flatten(0, 1), True)
        offset = self.layout.leaf_offset
        leaves = reached[offset : offset + self.num_vars * num_inputs].view(self.num_vars, num_inputs, batch)
        mixture = _selected(leaves)
        return Trace(tuple(reversed(traces)), mixture, choose_states(mixture))

    @torch.no_grad()
    def mpe_trace(self, lam: Tensor, weights: LogWeights | None = None) -> tuple[Trace, Tensor]:
        """The MPE induced tree of each row and its log max-product value ``[B]`` (hard EM's E
        step); ``weights`` as in :meth:`log_likelihood`."""
        self.check_evidence(lam)
        weights = self.log_weights() if weights is None else weights
        upward = self._max_upward(lam, weights)

        def column(index: int, node: Tensor) -> Tensor:
            return argmax(self.sums[index].scores(upward.products[index], weights.sums[index], node), 1)

        def states(mixture: Tensor) -> Tensor:
            return upward.states.gather(1, mixture[:, None, :]).squeeze(1)

        return self._decode(lam.shape[0], column, states), upward.bank[-1]

    @torch.no_grad()
    def max_log_value(self, lam: Tensor, weights: LogWeights | None = None) -> Tensor:
        """``log max_{x, y} P(x, y, e)`` ``[B]``: the value of :meth:`mpe` without decoding
        its assignment (the max-product pass alone); ``weights`` as in :meth:`log_likelihood`."""
        self.check_evidence(lam)
        return self._max_upward(lam, self.log_weights() if weights is None else weights).bank[-1]

    def mpe(self, lam: Tensor, weights: LogWeights | None = None) -> MPEResult:
        """Thesis MPE: ``argmax_{x, y} P(x, y, e)`` over the unobserved variables ``x`` and the
        sums' hidden variables ``y``, with its log max-product value ``log max_{x, y} P(x, y, e)``.

        With soft evidence the likelihoods multiply in: ``max_{x, y} P(x, y) prod_v lam[v, x_v]``.
        Observed (one-hot) variables keep their state.  Ties go to the lowest index.
        """
        trace, log_value = self.mpe_trace(lam, weights)
        return MPEResult(trace.states.T.contiguous(), log_value)

    def sample(self, num_samples: int, generator: torch.Generator | None = None) -> Tensor:
        """``num_samples`` independent draws ``[N, V]`` from ``P(X)`` (ancestral sampling)."""
        if num_samples < 0:
            raise ValueError(f"num_samples must be >= 0, got {num_samples}")
        lam = unknown_evidence(num_samples, self.num_vars, self.num_states, self.dtype)
        return self.sample_conditional(lam.to(self.device), generator)

    @torch.no_grad()
    def sample_conditional(self, lam: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """One draw ``[B, V]`` from ``P(X | e_b)`` per evidence row (soft evidence as likelihoods).

        Top-down, each reached sum node picks a product with probability proportional to
        ``w * value`` under the evidence (Gumbel-max), which samples the exact posterior.
        """
        self.check_evidence(lam)
        weights = self.log_weights()
        bank = self._sum_bank(lam, weights)
        log_lam = lam.log()

        def column(index: int, node: Tensor) -> Tensor:
            layer = self.sums[index]
            return gumbel_argmax(layer.scores(layer.log_products(bank), weights.sums[index], node), 1, generator)

        def states(mixture: Tensor) -> Tensor:
            return self.inputs.sample_states(log_lam, weights.inputs, mixture, generator)

        return self._decode(lam.shape[0], column, states).states.T.contiguous()
