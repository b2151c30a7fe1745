"""The mapper on generated floors (topo_spn.data.synth): the COLD checks, and determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from topo_spn.data.synth import generate_floor
from topo_spn.graph.categories import RAW_LABELS
from topo_spn.mapping import MapperConfig, TopologicalMapper
from topo_spn.mapping.map_quality import RunReport, map_sequence
from topo_spn.mapping.thinning import thin_path

SEEDS = (0, 1)


def _drive(seed: int) -> tuple[RunReport, TopologicalMapper]:
    floor = generate_floor(seed)
    # Poses at 10 Hz, 5 cm apart: map when the robot moved 0.3 m, as the node does.
    config = MapperConfig(min_update_distance=0.3)
    path = thin_path(floor.poses[:, 1:3], config.min_update_distance)
    floor = dataclasses.replace(floor, poses=np.column_stack([np.arange(len(path)), path, np.zeros(len(path))]))
    mapper = TopologicalMapper(RAW_LABELS, config)
    return map_sequence(floor, mapper), mapper


def _snapshot(mapper: TopologicalMapper) -> tuple:
    topo_map = mapper.topo_map
    return sorted((p.id, p.x, p.y, p.placeholder) for p in topo_map.places.values()), sorted(topo_map.edges())


@pytest.fixture(scope="module")
def runs() -> dict[int, tuple[RunReport, TopologicalMapper]]:
    return {seed: _drive(seed) for seed in SEEDS}


@pytest.mark.parametrize("seed", SEEDS)
def test_synthetic_floor_checks(runs, seed: int) -> None:
    report, mapper = runs[seed]
    assert abs(report.median_nn - mapper.config.place_separation) <= 0.15
    assert report.crossing_edges == 0
    assert report.components == 1
    assert report.coverage >= 0.97
    assert report.category_tv <= 0.2


def test_same_seed_same_map(runs) -> None:
    _, mapper = runs[SEEDS[0]]
    _, again = _drive(SEEDS[0])
    assert _snapshot(again) == _snapshot(mapper)
