"""Query protocols (docs/design.md §8): what is hidden or corrupted, and which places are scored.

Each protocol turns one labelled map into a batch of evidence ``lam`` [B, N, C] over its
structure and a mask ``scored`` [B, N] of the places whose predictions count:

* ``random_mask``: hide a random 20 % of the places, score them (map completion);
* ``rooms``: hide one whole annotated room at a time, score its places (occluded regions);
* ``noisy``: soft evidence on every place, favouring the true class on 80 % of places and a
  random wrong class on 20 %; score every place;
* ``ball``: hide the places nearest (in graph hops) a random seed place, 20 % of the map,
  score them (an unexplored region that is not a room);
* ``graphspn_noisy``: GraphSPN's noisy-evidence experiment, six levels of normalised
  likelihoods with 20 % of the places corrupted; score every place, and the corrupted ones
  on their own;
* ``novelty``: not a query but labellings: the map as it is vs. with two classes swapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from topo_spn.evaluation.data import EvalMap
from topo_spn.graph.swap import swapped as swapped  # the novelty protocol's labelling, with the other protocols
from topo_spn.models.map_evidence import label_evidence

PROTOCOLS = ("random_mask", "rooms", "noisy", "ball", "graphspn_noisy", "novelty")
SWAPS: tuple[tuple[str, str], ...] = (("DW", "CR"), ("1PO", "2PO"), ("1PO", "CR"))

Range = tuple[float, float]


@dataclass(frozen=True)
class NoiseLevel:
    """Soft evidence of one place: the favoured class's likelihood ~ U(favoured), every
    other class's ~ U(other). Closer ranges = noisier local evidence."""

    name: str
    favoured: Range
    other: Range


NOISE_LEVELS: tuple[NoiseLevel, ...] = (
    NoiseLevel("low", (0.5, 0.7), (0.0, 0.2)),
    NoiseLevel("medium", (0.4, 0.6), (0.1, 0.3)),
    NoiseLevel("high", (0.3, 0.5), (0.2, 0.4)),
)


@dataclass(frozen=True)
class GraphSPNLevel:
    """One noise level of GraphSPN's noisy-evidence experiment, as (favoured, other) ranges:
    on a correct place the true class's likelihood ~ U(correct[0]) and every other class's
    ~ U(correct[1]) (GraphSPN's hi-c, lo-c); on a corrupted place a wrong class's ~
    U(corrupted[0]) and every other class's, the true one too, ~ U(corrupted[1]) (hi-ic,
    lo-ic), or with ``corrupted`` None the same likelihood for every class (GraphSPN's
    ``-unif``: the local classifier knows nothing there)."""

    name: str
    correct: tuple[Range, Range]
    corrupted: tuple[Range, Range] | None


# GraphSPN's noise levels 0-5, named 1-6; ``loc`` grows from level to level, so correct
# places favour their class less and less clearly.
GRAPHSPN_LEVELS: tuple[GraphSPNLevel, ...] = (
    GraphSPNLevel("1", ((0.5, 0.7), (0.0004, 0.00065)), None),
    GraphSPNLevel("2", ((0.5, 0.7), (0.002, 0.008)), ((0.5, 0.7), (0.22, 0.40))),
    GraphSPNLevel("3", ((0.5, 0.7), (0.014, 0.029)), ((0.5, 0.7), (0.22, 0.35))),
    GraphSPNLevel("4", ((0.5, 0.7), (0.04, 0.09001)), ((0.5, 0.7), (0.22, 0.315))),
    GraphSPNLevel("5", ((0.5, 0.7), (0.07, 0.13)), ((0.5, 0.7), (0.17, 0.22))),
    GraphSPNLevel("6", ((0.5, 0.7), (0.17, 0.234)), ((0.5, 0.7), (0.13, 0.155))),
)


@dataclass(frozen=True)
class QueryBatch:
    """Evidence ``lam`` [B, N, C] and the places scored [B, N]. ``corrupted`` [B, N], where a
    protocol gives it, marks the places whose evidence favours a wrong class: the runner
    scores them once more on their own, as they show whether a method overrules bad evidence."""

    lam: np.ndarray  # [B, N, C]
    scored: np.ndarray  # [B, N] bool
    corrupted: np.ndarray | None = None  # [B, N] bool


def _truth_evidence(m: EvalMap) -> np.ndarray:
    """[N, C] evidence with every labelled place clamped, unlabelled ones unknown."""
    return label_evidence(m.truth, len(m.categories))


def _hidden(m: EvalMap, scored: np.ndarray) -> QueryBatch:
    """The query that hides the ``scored`` places [B, N] and clamps every other one."""
    return QueryBatch(np.where(scored[..., None], 1.0, _truth_evidence(m)[None]), scored)


def _favouring(
    rng: np.random.Generator, favoured: np.ndarray, ranges: tuple[Range, Range], num_classes: int
) -> np.ndarray:
    """[..., C] likelihoods: class ``favoured[...]`` ~ U(ranges[0]), every other ~ U(ranges[1])."""
    lam = rng.uniform(*ranges[1], size=(*favoured.shape, num_classes))
    np.put_along_axis(lam, favoured[..., None], rng.uniform(*ranges[0], size=(*favoured.shape, 1)), axis=-1)
    return lam


def _wrong_classes(rng: np.random.Generator, truth: np.ndarray, repeats: int, num_classes: int) -> np.ndarray:
    """[repeats, N] a uniformly random class other than ``truth`` [N] for every place."""
    return (truth[None] + rng.integers(1, num_classes, size=(repeats, truth.size))) % num_classes


def random_mask(m: EvalMap, rng: np.random.Generator, fraction: float = 0.2, repeats: int = 5) -> QueryBatch:
    labelled = m.truth >= 0
    return _hidden(m, (rng.random((repeats, m.truth.size)) < fraction) & labelled)


def room_occlusion(m: EvalMap, rng: np.random.Generator) -> QueryBatch:
    """One query per annotated room (order shuffled), hiding all of its places."""
    rooms = rng.permutation(np.unique(m.rooms))
    return _hidden(m, (m.rooms[None, :] == rooms[:, None]) & (m.truth >= 0)[None, :])


def ball_occlusion(m: EvalMap, rng: np.random.Generator, fraction: float = 0.2, repeats: int = 5) -> QueryBatch:
    """Per query a random labelled seed place and its breadth-first ball: the seed, its
    neighbours, theirs, ... until ``round(fraction · N)`` places (at least the seed) are
    hidden, the last layer only partly, in a random order. The ball never leaves the seed's
    component: where that is smaller, all of it is hidden. Hidden labelled places are scored;
    hiding an unlabelled place changes nothing (its evidence is unknown anyway)."""
    labelled = m.truth >= 0
    if not labelled.any():
        raise ValueError(f"map {m.name!r} has no labelled place to seed a ball")
    n = m.truth.size
    edges = m.topo_map.arrays().edges
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    seeds = rng.choice(np.flatnonzero(labelled), size=repeats)
    hops = shortest_path(graph, directed=False, unweighted=True, indices=seeds).reshape(repeats, n)
    order = np.lexsort((rng.random((repeats, n)), hops), axis=-1)  # by hops, ties at random
    hidden = np.zeros((repeats, n), dtype=bool)
    np.put_along_axis(hidden, order[:, : max(1, round(fraction * n))], True, axis=1)
    return _hidden(m, hidden & np.isfinite(hops) & labelled[None])


def noisy_evidence(
    m: EvalMap, rng: np.random.Generator, level: NoiseLevel, wrong_fraction: float = 0.2, repeats: int = 3
) -> QueryBatch:
    n, c = m.truth.size, len(m.categories)
    truth = np.maximum(m.truth, 0)
    wrong = rng.random((repeats, n)) < wrong_fraction
    favoured = np.where(wrong, _wrong_classes(rng, truth, repeats, c), truth[None])
    lam = _favouring(rng, favoured, (level.favoured, level.other), c)
    lam = np.maximum(lam, 1e-3)  # likelihoods stay positive: no class is ruled out
    return QueryBatch(lam, np.broadcast_to(m.truth >= 0, (repeats, n)).copy())


def graphspn_noisy_evidence(
    m: EvalMap, rng: np.random.Generator, level: GraphSPNLevel, corrupted_fraction: float = 0.2, repeats: int = 3
) -> QueryBatch:
    """GraphSPN's noisy local evidence (see :class:`GraphSPNLevel`): every labelled place
    gets a likelihood vector normalised to sum 1, a random ``corrupted_fraction`` of them
    (per repeat) one that favours a uniformly random wrong class (or none, at level 1).
    Unlabelled places stay unknown. Every labelled place is scored."""
    n, c = m.truth.size, len(m.categories)
    labelled = m.truth >= 0
    truth = np.maximum(m.truth, 0)
    corrupted = (rng.random((repeats, n)) < corrupted_fraction) & labelled[None]
    wrong = _wrong_classes(rng, truth, repeats, c)
    correct_lam = _favouring(rng, np.broadcast_to(truth, (repeats, n)), level.correct, c)
    corrupted_lam = np.ones((repeats, n, c)) if level.corrupted is None else _favouring(rng, wrong, level.corrupted, c)
    lam = np.where(corrupted[..., None], corrupted_lam, correct_lam)
    lam = np.where(labelled[None, :, None], lam / lam.sum(axis=-1, keepdims=True), 1.0)
    return QueryBatch(lam, np.broadcast_to(labelled, (repeats, n)).copy(), corrupted)
