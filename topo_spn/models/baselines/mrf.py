"""The pairwise-MRF baseline: a pairwise Markov random field on the map's edges with
potentials from co-occurrence counts, marginals by loopy belief propagation (sum-product)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.special import logsumexp

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.baselines.counts import (
    SMOOTHING,
    class_prior,
    edge_labels,
    mean_over_labelled,
    neighbour_counts,
    own_class,
)
from topo_spn.models.map_evidence import labels as map_labels


@dataclass(frozen=True)
class PairwiseMRF:
    """``P(x) ∝ prod_v phi(x_v) prod_(u,v) psi(x_u, x_v)`` on the map's edges.

    ``phi`` is the class prior; ``psi(a, b) = P(a, b) / (P(a) P(b))`` from class-pair counts
    over training edges (symmetric, smoothed), so ``psi > 1`` for pairs that co-occur more
    than chance. Marginals by damped loopy BP in log space, vectorised over directed edges
    and over the evidence batch.
    """

    categories: tuple[str, ...]
    log_unary: np.ndarray  # [C]
    log_pairwise: np.ndarray  # [C, C] symmetric
    iterations: int = 50
    damping: float = 0.5
    tolerance: float = 1e-6
    name: str = "pairwise MRF"

    @classmethod
    def fit(cls, maps: Sequence[TopoMap], categories: tuple[str, ...]) -> PairwiseMRF:
        c = len(categories)
        pairs = np.zeros((c, c))
        for m in maps:
            a, b = edge_labels(m, map_labels(m, categories))
            both = (a >= 0) & (b >= 0)
            np.add.at(pairs, (a[both], b[both]), 1.0)
        pairs = pairs + pairs.T + SMOOTHING
        joint = pairs / pairs.sum()
        edge_marginal = joint.sum(axis=1)
        log_pairwise = np.log(joint) - np.log(edge_marginal)[:, None] - np.log(edge_marginal)[None, :]
        return cls(tuple(categories), np.log(class_prior(maps, categories)), log_pairwise)

    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        arrays = topo_map.arrays()
        batch, n, c = lam.shape
        with np.errstate(divide="ignore"):
            log_node = np.log(lam) + self.log_unary  # [B, N, C]
        if arrays.edges.size == 0:
            return _softmax(log_node)
        src = np.concatenate([arrays.edges[:, 0], arrays.edges[:, 1]])
        dst = np.concatenate([arrays.edges[:, 1], arrays.edges[:, 0]])
        m = src.size
        reverse = np.concatenate([np.arange(m // 2, m), np.arange(m // 2)])
        incoming = scipy.sparse.csr_matrix((np.ones(m), (dst, np.arange(m))), shape=(n, m))
        messages = np.full((batch, m, c), -np.log(c))
        for _ in range(self.iterations):
            total = log_node + _sparse_sum(incoming, messages)  # [B, N, C]
            cavity = total[:, src] - messages[:, reverse]  # exclude the message from the target
            new = logsumexp(cavity[..., :, None] + self.log_pairwise[None, None], axis=2)
            new -= logsumexp(new, axis=2, keepdims=True)
            new = np.logaddexp(np.log(self.damping) + messages, np.log1p(-self.damping) + new)
            change = np.max(np.abs(new - messages))
            messages = new
            if change < self.tolerance:
                break
        return _softmax(log_node + _sparse_sum(incoming, messages))

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        """Mean -log P(x_v | labels of v's neighbours) (pseudo-likelihood; no partition function)."""
        context = neighbour_counts(topo_map, labels, len(self.categories))
        scores = self.log_unary + context @ self.log_pairwise  # [B, N, C]
        conditional = scores - logsumexp(scores, axis=2, keepdims=True)
        return -mean_over_labelled(own_class(conditional, labels), labels)


def _softmax(log_values: np.ndarray) -> np.ndarray:
    return np.exp(log_values - logsumexp(log_values, axis=-1, keepdims=True))


def _sparse_sum(incoming: scipy.sparse.csr_matrix, messages: np.ndarray) -> np.ndarray:
    """[B, N, C] sum of each place's incoming messages [B, M, C]."""
    batch, m, c = messages.shape
    flat = messages.transpose(1, 0, 2).reshape(m, batch * c)
    return (incoming @ flat).reshape(-1, batch, c).transpose(1, 0, 2)
