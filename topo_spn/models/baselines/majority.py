"""The majority baseline: the class prior alone (the most frequent class, tempered by evidence)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.baselines.counts import class_prior, mean_over_labelled, normalise


@dataclass(frozen=True)
class Majority:
    """Class frequencies of the training maps; posterior = prior x evidence, per place."""

    categories: tuple[str, ...]
    prior: np.ndarray
    name: str = "majority"

    @classmethod
    def fit(cls, maps: Sequence[TopoMap], categories: tuple[str, ...]) -> Majority:
        return cls(tuple(categories), class_prior(maps, categories))

    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        return normalise(lam * self.prior)

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        return -mean_over_labelled(np.log(self.prior)[np.maximum(labels, 0)], labels)
