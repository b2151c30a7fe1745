"""Components carried over a map's growth equal those found from scratch, numbering included."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.graph.grown_components import FEW_JOINS, grown_components
from topo_spn.graph.partition_update import structure_change
from topo_spn.graph.templates import PlaceGraph


def _random_edges(num_places: int, count: int, rng: np.random.Generator) -> np.ndarray:
    edges = rng.integers(0, num_places, (count, 2))
    return edges[edges[:, 0] != edges[:, 1]]


@pytest.mark.parametrize("seed", range(25))
@pytest.mark.parametrize("most_added", [6, 3 * FEW_JOINS])  # joined one by one, and by scipy
def test_growing_a_random_map_keeps_the_components_of_a_fresh_count(seed: int, most_added: int) -> None:
    rng = np.random.default_rng(seed)
    num_places = int(rng.integers(1, 40))
    edges = _random_edges(num_places, int(rng.integers(0, 30)), rng)  # several components, isolated places
    labels = PlaceGraph.from_edges(num_places, edges).components()
    for _ in range(6):
        grown = num_places + int(rng.integers(0, 5))
        added = _random_edges(grown, int(rng.integers(0, most_added)), rng)
        new_edges = np.concatenate([edges, added])
        change = structure_change(np.arange(num_places), edges, np.arange(grown), new_edges)
        assert change.only_grew
        labels = grown_components(labels, grown, change.added)
        np.testing.assert_array_equal(labels, PlaceGraph.from_edges(grown, new_edges).components())
        num_places, edges = grown, new_edges


def test_an_edge_to_a_new_place_joins_it_and_a_new_bridge_merges_components() -> None:
    labels = np.array([0, 0, 1, 2])  # {0, 1}, {2}, {3}
    np.testing.assert_array_equal(grown_components(labels, 6, np.array([[3, 4], [1, 2]])), [0, 0, 0, 1, 1, 2])
    np.testing.assert_array_equal(grown_components(np.zeros(0, dtype=np.int64), 2, np.zeros((0, 2))), [0, 1])
