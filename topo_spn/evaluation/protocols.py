"""Query protocols (DESIGN.md §8): what is hidden or corrupted, and which places are scored.

Each protocol turns one labelled map into a batch of evidence ``lam`` [B, N, C] over its
structure and a mask ``scored`` [B, N] of the places whose predictions count:

* ``random_mask``: hide a random 20 % of the places, score them (map completion);
* ``rooms``: hide one whole annotated room at a time, score its places (occluded regions);
* ``noisy``: soft evidence on every place, favouring the true class on 80 % of places and a
  random wrong class on 20 %; score every place (the GraphSPN protocol);
* ``novelty``: not a query but labellings: the map as it is vs. with two classes swapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topo_spn.evaluation.data import EvalMap
from topo_spn.models.map_evidence import label_evidence

PROTOCOLS = ("random_mask", "rooms", "noisy", "novelty")
SWAPS: tuple[tuple[str, str], ...] = (("DW", "CR"), ("1PO", "2PO"), ("1PO", "CR"))


@dataclass(frozen=True)
class NoiseLevel:
    """Soft evidence of one place: the favoured class's likelihood ~ U(favoured), every
    other class's ~ U(other). Closer ranges = noisier local evidence."""

    name: str
    favoured: tuple[float, float]
    other: tuple[float, float]


NOISE_LEVELS: tuple[NoiseLevel, ...] = (
    NoiseLevel("low", (0.5, 0.7), (0.0, 0.2)),
    NoiseLevel("medium", (0.4, 0.6), (0.1, 0.3)),
    NoiseLevel("high", (0.3, 0.5), (0.2, 0.4)),
)


@dataclass(frozen=True)
class QueryBatch:
    lam: np.ndarray  # [B, N, C]
    scored: np.ndarray  # [B, N] bool


def _clamped(m: EvalMap) -> np.ndarray:
    """[N, C] evidence with every labelled place clamped, unlabelled ones unknown."""
    return label_evidence(m.truth, len(m.categories))


def random_mask(m: EvalMap, rng: np.random.Generator, fraction: float = 0.2, repeats: int = 5) -> QueryBatch:
    labelled = m.truth >= 0
    scored = (rng.random((repeats, m.truth.size)) < fraction) & labelled
    lam = np.where(scored[..., None], 1.0, _clamped(m)[None])
    return QueryBatch(lam, scored)


def room_occlusion(m: EvalMap, rng: np.random.Generator) -> QueryBatch:
    """One query per annotated room (order shuffled), hiding all of its places."""
    rooms = rng.permutation(np.unique(m.rooms))
    scored = (m.rooms[None, :] == rooms[:, None]) & (m.truth >= 0)[None, :]
    lam = np.where(scored[..., None], 1.0, _clamped(m)[None])
    return QueryBatch(lam, scored)


def noisy_evidence(
    m: EvalMap, rng: np.random.Generator, level: NoiseLevel, wrong_fraction: float = 0.2, repeats: int = 3
) -> QueryBatch:
    n, c = m.truth.size, len(m.categories)
    truth = np.maximum(m.truth, 0)
    wrong = rng.random((repeats, n)) < wrong_fraction
    shift = rng.integers(1, c, size=(repeats, n))  # a uniformly random other class
    favoured = np.where(wrong, (truth[None] + shift) % c, truth[None])
    lam = rng.uniform(*level.other, size=(repeats, n, c))
    np.put_along_axis(lam, favoured[..., None], rng.uniform(*level.favoured, size=(repeats, n, 1)), axis=2)
    lam = np.maximum(lam, 1e-3)  # likelihoods stay positive: no class is ruled out
    return QueryBatch(lam, np.broadcast_to(m.truth >= 0, (repeats, n)).copy())


def swapped(truth: np.ndarray, a: int, b: int) -> np.ndarray:
    """``truth`` with classes a and b exchanged."""
    return np.where(truth == a, b, np.where(truth == b, a, truth))
