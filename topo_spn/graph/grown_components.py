"""Connected components of a map that only grew, from the previous revision's.

The instance SPN mixes its partitions per connected component, so every revision needs
its components. Found from scratch (``PlaceGraph.components``, scipy over every edge) that
cost 2.2 ms per update of a 10,000-place map; a robot's map mostly only grows (places
and edges added, none removed), and then the new components are the old ones joined by
the added edges: a graph with one node per old component or new place, and an edge per
added edge (docs/design.md, "Growing maps").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from topo_spn.graph.sorted_keys import unique_keys_inverse


def grown_components(previous: np.ndarray, num_places: int, added: np.ndarray) -> np.ndarray:
    """[num_places] component labels of a map whose first ``previous.size`` places keep
    their edges and labels ``previous`` (numbered as below), and which gained the edges
    ``added`` [A, 2] (index pairs) and places ``previous.size`` .. ``num_places - 1``.

    Numbered as ``PlaceGraph.components`` numbers them: by each component's first place."""
    old_count = int(previous.max()) + 1 if previous.size else 0
    provisional = np.concatenate([previous, old_count + np.arange(num_places - previous.size)])
    nodes = old_count + num_places - previous.size
    ends = provisional[np.asarray(added, dtype=np.int64).reshape(-1, 2)]
    joins = scipy.sparse.coo_matrix((np.ones(ends.shape[0]), (ends[:, 0], ends[:, 1])), shape=(nodes, nodes))
    merged = scipy.sparse.csgraph.connected_components(joins, directed=False)[1][provisional]
    _, first_place, inverse = unique_keys_inverse(merged)
    rank = np.empty(first_place.size, dtype=np.int64)
    rank[np.argsort(first_place)] = np.arange(first_place.size)
    return rank[inverse]
