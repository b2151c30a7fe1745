"""Map limits refuse what would take a node's memory, with the reason, before any work."""

from __future__ import annotations

import numpy as np

from topo_spn.graph.limits import MapLimits


def test_a_star_is_refused_by_its_hub_and_a_building_passes() -> None:
    limits = MapLimits(max_places=1000, max_degree=8)
    hub = np.zeros(20, dtype=np.int64)
    spokes = np.arange(1, 21)
    assert limits.problem(21, hub, spokes) == "place 0 has 20 neighbours, over the limit of 8 (parameter max_degree)"
    ring = np.arange(30)
    assert limits.problem(30, ring, (ring + 1) % 30) is None
    assert limits.problem(30, np.zeros(0), np.zeros(0)) is None


def test_repeated_edges_count_once_and_size_is_bounded() -> None:
    limits = MapLimits(max_places=10, max_degree=2)
    a, b = np.array([0, 1, 1, 0, 2]), np.array([1, 0, 2, 1, 1])  # 0-1 three times, 1-2 twice
    assert limits.problem(3, a, b) is None
    assert limits.problem(11, a, b) == "11 places exceed the limit of 10 (parameter max_places)"
