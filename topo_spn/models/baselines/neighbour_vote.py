"""The neighbour-vote baseline: each place takes the classes of its neighbours, iterated so
that votes reach places whose neighbours are unknown too."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.baselines.counts import (
    class_prior,
    mean_over_labelled,
    neighbour_counts,
    neighbour_matrix,
    normalise,
    own_class,
)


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
        return cls(tuple(categories), class_prior(maps, categories))

    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        adjacency = neighbour_matrix(topo_map)
        batch, n, c = lam.shape
        belief = normalise(lam * self.prior)
        for _ in range(self.sweeps):
            votes = adjacency @ belief.transpose(1, 0, 2).reshape(n, batch * c)
            votes = votes.reshape(n, batch, c).transpose(1, 0, 2) + self.smoothing * self.prior
            belief = normalise(lam * votes)
        return belief

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        """Mean -log of each place's vote share for its own class, given its neighbours' labels."""
        votes = neighbour_counts(topo_map, labels, len(self.categories))
        share = normalise(votes + self.smoothing * self.prior)
        return -mean_over_labelled(np.log(own_class(share, labels)), labels)
