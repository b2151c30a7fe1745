"""What the baselines count on training maps and read off a map: smoothed class
frequencies, the map's adjacency and class pairs of its edges, and means over its
labelled places."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.map_evidence import labels as map_labels

SMOOTHING = 1.0  # Laplace pseudo-count of every class and class pair


def normalise(values: np.ndarray) -> np.ndarray:
    return values / values.sum(axis=-1, keepdims=True)


def class_counts(maps: Sequence[TopoMap], categories: tuple[str, ...]) -> np.ndarray:
    counts = np.zeros(len(categories))
    for m in maps:
        y = map_labels(m, categories)
        counts += np.bincount(y[y >= 0], minlength=len(categories))
    return counts


def class_prior(maps: Sequence[TopoMap], categories: tuple[str, ...]) -> np.ndarray:
    """[C] class frequencies of the training maps, smoothed by :data:`SMOOTHING`."""
    return normalise(class_counts(maps, categories) + SMOOTHING)


def edge_labels(topo_map: TopoMap, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels at both ends of every edge where both ends are labelled: ([B, E'], [B, E'])."""
    edges = topo_map.arrays().edges
    return labels[..., edges[:, 0]], labels[..., edges[:, 1]]


def neighbour_matrix(topo_map: TopoMap) -> scipy.sparse.csr_matrix:
    """[N, N] symmetric 0/1 adjacency."""
    arrays = topo_map.arrays()
    n, e = arrays.num_places, arrays.edges
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    return scipy.sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))


def neighbour_counts(topo_map: TopoMap, labels: np.ndarray, num_classes: int) -> np.ndarray:
    """[B, N, C] how many of each place's neighbours have each class in ``labels`` [B, N]
    (unlabelled neighbours count for none)."""
    adjacency = neighbour_matrix(topo_map)
    batch, n = labels.shape
    onehot = np.eye(num_classes)[np.maximum(labels, 0)] * (labels >= 0)[..., None]
    flat = adjacency @ onehot.transpose(1, 0, 2).reshape(n, batch * num_classes)
    return flat.reshape(n, batch, num_classes).transpose(1, 0, 2)


def own_class(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """[B, N] each place's entry of ``values`` [B, N, C] for its own class in ``labels``."""
    return np.take_along_axis(values, np.maximum(labels, 0)[..., None], axis=2)[..., 0]


def mean_over_labelled(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """[B] mean of ``values`` [B, N] over labelled places (0 for a map with none)."""
    mask = labels >= 0
    return np.where(mask, values, 0.0).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)
