"""The mapper on real COLD floors, driven along a sequence's place positions (skipped when
the COLD data is absent). The per-floor numbers of all floors: ``bench/mapper.py --quality``."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.data.grid import FREE
from topo_spn.graph.categories import RAW_LABELS
from topo_spn.mapping import TopologicalMapper
from topo_spn.mapping.map_quality import RunReport, map_sequence

SEQUENCES = ("Stockholm/floor4_cloudy_a1", "Freiburg/seq1_cloudy1")


@pytest.fixture(scope="module", params=SEQUENCES)
def run(request: pytest.FixtureRequest, cold_dir) -> tuple[RunReport, TopologicalMapper, object]:
    from topo_spn.data.cold import load_cold_sequence

    sequence = load_cold_sequence(cold_dir / "topomaps" / request.param)
    mapper = TopologicalMapper(RAW_LABELS)
    return map_sequence(sequence, mapper), mapper, sequence


def test_places_are_about_d_n_apart(run) -> None:
    report, mapper, _ = run
    assert abs(report.median_nn - mapper.config.place_separation) <= 0.15
    assert 0.5 <= report.places / len(run[2].topo_map) <= 1.5


def test_no_edge_crosses_an_occupied_cell_and_the_map_is_connected(run) -> None:
    report, _, _ = run
    assert report.crossing_edges == 0
    assert report.components == 1


def test_the_free_space_the_robot_passed_is_covered(run) -> None:
    report, mapper, sequence = run
    assert report.coverage >= 0.97
    placeholders = np.array([(p.x, p.y) for p in mapper.topo_map.places.values() if p.placeholder])
    row, col = sequence.grid.world_to_cell(placeholders[:, 0], placeholders[:, 1])
    assert np.all(sequence.grid.data[row, col] == FREE)  # never in unknown or occupied space


def test_category_proportions_match_the_cold_map(run) -> None:
    report, _, _ = run
    assert report.category_tv <= 0.2
    for category in ("CR", "DW"):
        assert abs(report.proportions.get(category, 0) - report.reference_proportions.get(category, 0)) <= 0.1
