"""Evidence of a topological map for a model: what every place says about its category.

One rule for every model (template SPN and baselines), so that they answer the same query:

* a visited place with an observed category is clamped (one-hot indicator row);
* a place with soft evidence (classifier likelihoods, ``Place.evidence``) uses it as the
  indicator row (likelihoods: only ratios matter);
* anything else, and every placeholder (not visited, so nothing observed; its
  ``category``, if set, is ignored), has a row of ones: it is inferred.
"""

from __future__ import annotations

import numpy as np

from topo_spn.graph.row_tests import all_per_row
from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.errors import ModelError


class CategoryMismatchError(ModelError, ValueError):
    """A map's category set differs from the model's."""


def category_permutation(map_categories: tuple[str, ...], categories: tuple[str, ...]) -> np.ndarray:
    """Index into the map's categories for each model category (same set, any order)."""
    if set(map_categories) != set(categories) or len(map_categories) != len(categories):
        raise CategoryMismatchError(
            f"the map's categories {list(map_categories)} are not the model's {list(categories)}"
        )
    lookup = {name: i for i, name in enumerate(map_categories)}
    return np.array([lookup[name] for name in categories], dtype=np.int64)


def map_evidence(topo_map: TopoMap, categories: tuple[str, ...]) -> np.ndarray:
    """[N, C] indicator values of ``topo_map`` in ``categories`` order (module docstring)."""
    arrays = topo_map.arrays()
    perm = category_permutation(topo_map.categories, tuple(categories))
    inverse = np.argsort(perm)
    observed = np.where(arrays.category_index >= 0, inverse[np.maximum(arrays.category_index, 0)], -1)
    observed = np.where(arrays.placeholder, -1, observed)
    lam = arrays.evidence[:, perm].astype(np.float64, copy=True)
    rows = np.nonzero(observed >= 0)[0]
    lam[rows] = 0.0
    lam[rows, observed[rows]] = 1.0
    return lam


def label_evidence(labels: np.ndarray, num_categories: int) -> np.ndarray:
    """[..., N, C] evidence of category labels [..., N] (-1 = unknown): a one-hot row clamps
    a labelled place, a row of ones leaves an unknown one to be inferred. The one rule by
    which training, evaluation and the benchmarks turn ground truth into a query, so that
    every method is asked the same question."""
    labels = np.asarray(labels)
    return np.where((labels >= 0)[..., None], np.eye(num_categories)[np.maximum(labels, 0)], 1.0)


def observed_categories(lam: np.ndarray) -> np.ndarray:
    """[N] the clamped category of each one-hot row of ``lam``, -1 for other rows."""
    one_hot = all_per_row((lam == 0) | (lam == 1)) & (lam.sum(axis=-1) == 1)
    return np.where(one_hot, lam.argmax(axis=-1), -1)


def informed_places(lam: np.ndarray) -> np.ndarray:
    """[N] places whose row says anything (not constant): the ones a likelihood is about."""
    return ~all_per_row(lam == lam[..., :1])


def labels(topo_map: TopoMap, categories: tuple[str, ...]) -> np.ndarray:
    """[N] category index of every place, placeholders included (-1 where unlabelled): the
    ground truth of a labelled map, which training and evaluation read."""
    arrays = topo_map.arrays()
    inverse = np.argsort(category_permutation(topo_map.categories, tuple(categories)))
    return np.where(arrays.category_index >= 0, inverse[np.maximum(arrays.category_index, 0)], -1).astype(np.int64)
