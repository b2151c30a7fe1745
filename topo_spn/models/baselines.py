"""Baselines the template method is measured against (docs/design.md §8).

* :class:`Majority`: the class prior alone (the most frequent class, tempered by evidence).
* :class:`NeighbourVote`: each place takes the classes of its neighbours, iterated so that
  votes reach places whose neighbours are unknown too.
* :class:`PairwiseMRF`: a pairwise Markov random field on the map's edges with potentials
  from co-occurrence counts, marginals by loopy belief propagation (sum-product).

All share one interface with the template method's adapter (see
:mod:`topo_spn.evaluation.methods`): ``marginals(topo_map, lam[B, N, C]) -> [B, N, C]`` for
batches of evidence over one map's structure, and ``novelty(topo_map, labels[B, N]) -> [B]``,
a per-place negative log-(pseudo-)likelihood of full labellings (higher = more novel).
Evidence ``lam`` follows :mod:`topo_spn.models.map_evidence` (one-hot = clamped, ones =
unknown, otherwise likelihoods).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.special import logsumexp

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.map_evidence import labels as map_labels

SMOOTHING = 1.0  # Laplace pseudo-count of every class and class pair


def _normalise(values: np.ndarray) -> np.ndarray:
    return values / values.sum(axis=-1, keepdims=True)


def _class_counts(maps: Sequence[TopoMap], categories: tuple[str, ...]) -> np.ndarray:
    counts = np.zeros(len(categories))
    for m in maps:
        y = map_labels(m, categories)
        counts += np.bincount(y[y >= 0], minlength=len(categories))
    return counts


def _edge_labels(topo_map: TopoMap, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels at both ends of every edge where both ends are labelled: ([B, E'], [B, E'])."""
    edges = topo_map.arrays().edges
    return labels[..., edges[:, 0]], labels[..., edges[:, 1]]


def _neighbour_matrix(topo_map: TopoMap) -> scipy.sparse.csr_matrix:
    """[N, N] symmetric 0/1 adjacency."""
    arrays = topo_map.arrays()
    n, e = arrays.num_places, arrays.edges
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    return scipy.sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))


def _mean_over_labelled(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """[B] mean of ``values`` [B, N] over labelled places (0 for a map with none)."""
    mask = labels >= 0
    return np.where(mask, values, 0.0).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)


@dataclass(frozen=True)
class Majority:
    """Class frequencies of the training maps; posterior = prior x evidence, per place."""

    categories: tuple[str, ...]
    prior: np.ndarray
    name: str = "majority"

    @classmethod
    def fit(cls, maps: Sequence[TopoMap], categories: tuple[str, ...]) -> Majority:
        return cls(tuple(categories), _normalise(_class_counts(maps, categories) + SMOOTHING))

    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        return _normalise(lam * self.prior)

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        return -_mean_over_labelled(np.log(self.prior)[np.maximum(labels, 0)], labels)


@dataclass(frozen=True)
class NeighbourVote:
    """Each place's belief is its evidence times a vote: ``smoothing`` x prior plus the sum of
    its neighbours' beliefs; ``sweeps`` rounds carry votes across unknown stretches."""

    categories: tuple[str, ...]
    prior: np.ndarray
    smoothing: float = 0.5
    sweeps: int = 10
    name: str = "neighbour vote"

    @classmethod
    def fit(cls, maps: Sequence[TopoMap], categories: tuple[str, ...]) -> NeighbourVote:
        return cls(tuple(categories), _normalise(_class_counts(maps, categories) + SMOOTHING))

    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        adjacency = _neighbour_matrix(topo_map)
        batch, n, c = lam.shape
        belief = _normalise(lam * self.prior)
        for _ in range(self.sweeps):
            votes = adjacency @ belief.transpose(1, 0, 2).reshape(n, batch * c)
            votes = votes.reshape(n, batch, c).transpose(1, 0, 2) + self.smoothing * self.prior
            belief = _normalise(lam * votes)
        return belief

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        """Mean -log of each place's vote share for its own class, given its neighbours' labels."""
        adjacency = _neighbour_matrix(topo_map)
        batch, n = labels.shape
        c = len(self.categories)
        onehot = np.eye(c)[np.maximum(labels, 0)] * (labels >= 0)[..., None]
        votes = (adjacency @ onehot.transpose(1, 0, 2).reshape(n, batch * c)).reshape(n, batch, c).transpose(1, 0, 2)
        share = _normalise(votes + self.smoothing * self.prior)
        own = np.take_along_axis(share, np.maximum(labels, 0)[..., None], axis=2)[..., 0]
        return -_mean_over_labelled(np.log(own), labels)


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
            a, b = _edge_labels(m, map_labels(m, categories))
            both = (a >= 0) & (b >= 0)
            np.add.at(pairs, (a[both], b[both]), 1.0)
        pairs = pairs + pairs.T + SMOOTHING
        joint = pairs / pairs.sum()
        edge_marginal = joint.sum(axis=1)
        log_pairwise = np.log(joint) - np.log(edge_marginal)[:, None] - np.log(edge_marginal)[None, :]
        prior = _normalise(_class_counts(maps, categories) + SMOOTHING)
        return cls(tuple(categories), np.log(prior), log_pairwise)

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
        adjacency = _neighbour_matrix(topo_map)
        batch, n = labels.shape
        c = len(self.categories)
        onehot = np.eye(c)[np.maximum(labels, 0)] * (labels >= 0)[..., None]
        context = (adjacency @ onehot.transpose(1, 0, 2).reshape(n, batch * c)).reshape(n, batch, c).transpose(1, 0, 2)
        scores = self.log_unary + context @ self.log_pairwise  # [B, N, C]
        conditional = scores - logsumexp(scores, axis=2, keepdims=True)
        own = np.take_along_axis(conditional, np.maximum(labels, 0)[..., None], axis=2)[..., 0]
        return -_mean_over_labelled(own, labels)


def _softmax(log_values: np.ndarray) -> np.ndarray:
    return np.exp(log_values - logsumexp(log_values, axis=-1, keepdims=True))


def _sparse_sum(incoming: scipy.sparse.csr_matrix, messages: np.ndarray) -> np.ndarray:
    """[B, N, C] sum of each place's incoming messages [B, M, C]."""
    batch, m, c = messages.shape
    flat = messages.transpose(1, 0, 2).reshape(m, batch * c)
    return (incoming @ flat).reshape(-1, batch, c).transpose(1, 0, 2)


BASELINES = {"majority": Majority, "neighbour vote": NeighbourVote, "pairwise MRF": PairwiseMRF}
