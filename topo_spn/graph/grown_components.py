"""Connected components of a map that only grew, from the previous revision's.

The instance SPN mixes its partitions per connected component, so every revision needs
its components. Found from scratch (``PlaceGraph.components``, scipy over every edge) that
cost 2.2 ms per update of a 10,000-place map; a robot's map mostly only grows (places
and edges added, none removed), and then the new components are the old ones joined by
the added edges: a graph with one node per old component or new place, and an edge per
added edge (docs/design.md, "Growing maps"). A robot's update adds a handful of edges;
joining those one by one took 0.1 ms where scipy's sparse graph cost 0.6 ms whatever its
size, so scipy is asked only past ``FEW_JOINS`` edges.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from topo_spn.graph.sorted_keys import unique_keys_inverse

FEW_JOINS = 64  # added edges joined one by one; more go through scipy


def grown_components(previous: np.ndarray, num_places: int, added: np.ndarray) -> np.ndarray:
    """[num_places] component labels of a map whose first ``previous.size`` places keep
    their edges and labels ``previous`` (numbered as below), and which gained the edges
    ``added`` [A, 2] (index pairs) and places ``previous.size`` .. ``num_places - 1``.

    Numbered as ``PlaceGraph.components`` numbers them: by each component's first place."""
    old_count = int(previous.max()) + 1 if previous.size else 0
    provisional = np.concatenate([previous, old_count + np.arange(num_places - previous.size)])
    nodes = old_count + num_places - previous.size
    ends = provisional[np.asarray(added, dtype=np.int64).reshape(-1, 2)]
    merged = _joined(ends, nodes)[provisional]
    _, first_place, inverse = unique_keys_inverse(merged)
    rank = np.empty(first_place.size, dtype=np.int64)
    rank[np.argsort(first_place)] = np.arange(first_place.size)
    return rank[inverse]


def _joined(ends: np.ndarray, nodes: int) -> np.ndarray:
    """[nodes] a label per node, equal exactly for the nodes that the edges ``ends`` [A, 2] join."""
    if ends.shape[0] > FEW_JOINS:
        joins = scipy.sparse.coo_matrix((np.ones(ends.shape[0]), (ends[:, 0], ends[:, 1])), shape=(nodes, nodes))
        return scipy.sparse.csgraph.connected_components(joins, directed=False)[1]
    parent: dict[int, int] = {}

    def root(node: int) -> int:
        while parent.get(node, node) != node:
            node = parent[node]
        return node

    for a, b in ends.tolist():
        first, second = root(a), root(b)
        if first != second:
            parent[max(first, second)] = min(first, second)
    labels = np.arange(nodes)
    if parent:
        joined = list(parent)
        labels[joined] = [root(node) for node in joined]
    return labels
