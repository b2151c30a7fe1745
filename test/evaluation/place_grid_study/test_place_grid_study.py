"""The thesis' place-grid experiments and figures: the cross-validation on synthetic floors
(every number and figure produced), the `topo-spn report` command, and the real COLD floors
(skipped without the data)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "models" / "place_grid"))
from test_place_grid_model import CONFIG, office_floor, one_torch_thread  # noqa: E402, F401 (the model tests' floors; module fixture)
from topo_spn.cli import main  # noqa: E402
from topo_spn.evaluation.metrics import auroc  # noqa: E402
from topo_spn.evaluation.place_grid_study.experiment import ExperimentConfig, cross_validate, load_floors, summarise  # noqa: E402
from topo_spn.evaluation.place_grid_study.output import write_report  # noqa: E402
from topo_spn.evaluation.place_grid_study.tasks import block_mask, hide_categories, random_cell_mask  # noqa: E402
from topo_spn.graph.swap import swap_labels  # noqa: E402
from topo_spn.models.place_grid.model import PlaceGridModel  # noqa: E402
from topo_spn.models.place_grid.projection import project_map  # noqa: E402
from topo_spn.models.place_grid.rotation import orientation_angles, project_orientations, rotate_map  # noqa: E402

SMALL = ExperimentConfig(occlusions=1, rotation_degrees=(0.0, 45.0, 90.0), rotation_maps=2)


def test_tasks() -> None:
    rng = np.random.default_rng(0)
    values = np.full(150, 4)
    values[7 * 10 + 5] = 1
    mask = block_mask(values, CONFIG.grid, 5, 4, rng)
    assert mask.sum() == 25 and mask[7 * 10 + 5]
    assert 10 < random_cell_mask(150, 0.2, rng).sum() < 50
    floor = office_floor(rng)
    swapped = swap_labels(floor, "DW", "CR")
    assert [p.category for p in swapped.places.values()].count("DW") == [
        p.category for p in floor.places.values()
    ].count("CR")
    hidden = hide_categories(floor, np.arange(len(floor)) % 2 == 0)
    assert sum(p.category is None for p in hidden.places.values()) == (len(floor) + 1) // 2


def test_cross_validation_writes_every_figure_and_number(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    floors = {f"floor{i}": [office_floor(rng) for _ in range(8)] for i in (1, 2)}
    results = cross_validate(floors, CONFIG, SMALL)
    assert [r.held_out for r in results] == ["floor1", "floor2"]
    for r in results:
        assert r.num_training == 8 and r.num_validation == 8 and len(r.history) == CONFIG.fit.epochs + 1
        assert set(r.grid_completion) == {"block", "random"}
        assert set(r.map_completion) == {"hidden places", "all places"}
        assert set(r.novelty) == {"none", "DW-CR", "1PO-2PO", "1PO-CR"}
        assert r.novelty["DW-CR"]["training"]["log_likelihood"] < r.novelty["none"]["training"]["log_likelihood"]
        # Exact invariance at multiples of 45 degrees; the plain SPN loses likelihood.
        for angle in ("45", "90"):
            assert r.rotation[angle]["rotation-invariant"]["log_likelihood"] == pytest.approx(
                r.rotation["0"]["rotation-invariant"]["log_likelihood"], abs=1e-3
            )
            assert r.rotation[angle]["plain"]["log_likelihood"] < r.rotation["0"]["plain"]["log_likelihood"]
    summary = summarise(results)
    assert summary["grid_completion"]["random"]["validation"]["SPN MPE"]["place cells"]["mean"] > 0.3
    paths = write_report(results, SMALL, tmp_path)
    for name in ("likelihood", "completion", "novelty", "map_update", "rotation"):
        png = tmp_path / "figures" / f"{name}.png"
        assert png in paths and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "results.json").read_text())
    assert len(data["folds"]) == 2 and "summary" in data
    text = (tmp_path / "summary.md").read_text()
    for heading in ("Likelihood", "Grid completion", "Map completion", "Novelty", "Rotation"):
        assert f"## {heading}" in text


def test_report_command_rejects_unknown_floors(cold_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", "--cold", str(cold_dir), "--folds", "floor9", "--no-progress"]) == 2
    assert "floor9" in capsys.readouterr().err


def test_stockholm_floors_project_and_rotate_exactly(cold_dir: Path) -> None:
    floors = load_floors(cold_dir)
    assert list(floors) == ["floor4", "floor5", "floor6", "floor7"]
    assert sum(len(v) for v in floors.values()) == 42
    model = PlaceGridModel.train(floors["floor4"][:2], CONFIG)  # only for the cell states
    for maps in floors.values():
        for topo_map in maps[:2]:
            upright = project_map(topo_map, CONFIG.grid, model.states)
            assert (upright.place_cell >= 0).mean() > 0.95  # the 22.5 x 15 m window holds the floor
            for j, angle in enumerate(orientation_angles(8)):
                turned = project_orientations(rotate_map(topo_map, angle), CONFIG.grid, model.states, 8)[j]
                np.testing.assert_array_equal(turned.values, upright.values)


def test_stockholm_held_out_floor_novelty(cold_dir: Path) -> None:
    floors = load_floors(cold_dir)
    training = [m for f in ("floor4", "floor5", "floor6") for m in floors[f]]
    model = PlaceGridModel.train(training, CONFIG)
    held_out = floors["floor7"]
    normal = model.log_likelihood(held_out)
    for a, b in (("DW", "CR"), ("1PO", "CR")):
        assert auroc(-normal, -model.log_likelihood([swap_labels(m, a, b) for m in held_out])) > 0.9
