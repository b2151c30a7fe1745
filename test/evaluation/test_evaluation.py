"""Evaluation: metrics, protocols, splits, the runner on synthetic buildings, the report,
and the train/eval commands (COLD ones skip without the data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from topo_spn.cli import main
from topo_spn.data.synth import generate_floors
from topo_spn.evaluation.data import DATA_SETTINGS, EvalMap, as_places, load_cold_eval_maps
from topo_spn.evaluation.metrics import Accuracy, auroc
from topo_spn.evaluation.output import format_report, write_json
from topo_spn.evaluation.protocols import NOISE_LEVELS, noisy_evidence, random_mask, room_occlusion, swapped
from topo_spn.evaluation.runner import EvalSettings, EvaluationError, run_evaluation
from topo_spn.evaluation.splits import SplitError, make_splits
from topo_spn.graph.categories import load_category_set
from topo_spn.models.map_evidence import label_evidence, labels
from topo_spn.models.template.config import TemplateConfig, TrainingSettings
from topo_spn.models.template.model import TemplateModel
from topo_spn.spn.learning import FitConfig

FAST_MODEL = {"train_partitions": 3, "partitions": 6, "fit": {"method": "soft_em", "epochs": 8}}


@pytest.fixture(scope="module")
def synthetic_maps() -> list[EvalMap]:
    """Six synthetic floors as two 'buildings' of three floors each."""
    category_set = load_category_set("thesis4")
    maps = []
    for i, seq in enumerate(generate_floors(6, seed=5)):
        topo_map = as_places(category_set.apply(seq.topo_map))
        rooms = np.arange(len(topo_map)) // 4  # stand-in rooms of four places
        building = "Stockholm" if i < 3 else "Freiburg"
        maps.append(EvalMap(seq.name, building, f"floor{i % 3}", topo_map, labels(topo_map, topo_map.categories), rooms))
    return maps


def test_accuracy_and_auroc() -> None:
    acc = Accuracy.of(np.array([0, 1, 1, 2, 2, 2]), np.array([0, 1, 2, 2, 2, -1]), ("a", "b", "c"))
    assert acc.overall == pytest.approx(4 / 5)
    assert acc.confusion == [[1, 0, 0], [0, 1, 0], [0, 1, 2]]  # rows: truth, columns: predicted
    assert acc.per_class == {"a": 1.0, "b": 1.0, "c": pytest.approx(2 / 3)}
    assert acc.macro == pytest.approx((1 + 1 + 2 / 3) / 3) and acc.counts == {"a": 1, "b": 1, "c": 3}
    assert np.isnan(Accuracy.of(np.array([0]), np.array([0]), ("a", "b")).per_class["b"])
    assert auroc(np.array([0.1, 0.2]), np.array([0.3, 0.4])) == 1.0
    assert auroc(np.array([0.3, 0.4]), np.array([0.1, 0.2])) == 0.0
    assert auroc(np.array([0.5, 0.5]), np.array([0.5])) == 0.5
    assert np.isnan(auroc(np.array([]), np.array([1.0])))


def test_label_evidence_clamps_labelled_places_and_leaves_the_rest_unknown() -> None:
    lam = label_evidence(np.array([[2, -1], [0, 1]]), 3)
    expected = [[[0.0, 0.0, 1.0], [1.0, 1.0, 1.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]
    assert lam.dtype == np.float64
    np.testing.assert_array_equal(lam, expected)


def test_protocols(synthetic_maps) -> None:
    m = synthetic_maps[0]
    rng = np.random.default_rng(0)
    batch = random_mask(m, rng, 0.2, repeats=4)
    assert batch.lam.shape == (4, len(m.truth), 4) and 0.1 < batch.scored.mean() < 0.3
    assert np.all(batch.lam[batch.scored] == 1.0)  # hidden places are unknown ...
    kept = ~batch.scored
    assert np.all(batch.lam[kept].argmax(axis=1) == np.broadcast_to(m.truth, kept.shape)[kept])  # ... the rest clamped
    rooms = room_occlusion(m, rng)
    assert rooms.lam.shape[0] == np.unique(m.rooms).size and np.all(rooms.scored.sum(axis=0) == 1)
    noisy = noisy_evidence(m, rng, NOISE_LEVELS[0], wrong_fraction=0.2, repeats=3)
    favoured_true = noisy.lam.argmax(axis=2) == m.truth[None]
    assert 0.7 < favoured_true.mean() < 0.9 and noisy.scored.all() and np.all(noisy.lam > 0)
    assert swapped(np.array([0, 1, 2, 3]), 2, 3).tolist() == [0, 1, 3, 2]


def test_splits(synthetic_maps) -> None:
    cross = make_splits("cross-building", synthetic_maps)
    assert [s.name for s in cross] == ["Freiburg->Stockholm", "Stockholm->Freiburg"]
    for split in cross:
        assert {m.building for m in split.train}.isdisjoint({m.building for m in split.test})
    floors = make_splits("floors", synthetic_maps)
    assert len(floors) == 3 and all(len(s.test) == 1 and len(s.train) == 2 for s in floors)
    with pytest.raises(SplitError):
        make_splits("random", synthetic_maps)
    with pytest.raises(EvaluationError):
        EvalSettings(protocols=("guessing",))


def test_run_evaluation_and_report(synthetic_maps, tmp_path: Path) -> None:
    torch.set_num_threads(1)
    training = TrainingSettings.from_dict({"model": FAST_MODEL})
    settings = EvalSettings(
        groups=("cross-building",), mask_repeats=2, noise_repeats=1, ball_repeats=2, graphspn_repeats=1
    )
    report = run_evaluation(synthetic_maps, training, settings, progress=False, data=DATA_SETTINGS["thesis4"])
    results = report.groups["cross-building"]
    graphspn = {f"graphspn_noisy {i}{part}" for i in range(1, 7) for part in ("", " corrupted")}
    assert set(results) == {"random_mask", "rooms", "noisy low", "noisy medium", "noisy high", "ball", *graphspn,
                            "novelty DW<->CR", "novelty 1PO<->2PO", "novelty 1PO<->CR"}
    places = {key: sum(results[key]["majority"]["counts"].values()) for key in results if not key.startswith("novelty")}
    assert places["graphspn_noisy 1"] == places["noisy low"]  # every place, once per repeat
    assert 0.1 < places["graphspn_noisy 3 corrupted"] / places["graphspn_noisy 3"] < 0.3
    assert 0.15 < places["ball"] / (2 * places["rooms"]) < 0.25  # two balls of a fifth of each map
    methods = {"template (map BP)", "template (prior mix)", "template (posterior)", "template (MPE)", "majority",
               "neighbour vote", "pairwise MRF"}
    assert set(results["random_mask"]) == methods
    # novelty once per measure: pseudo-likelihood (map BP) and log S (prior mix, shared by the others)
    assert set(results["novelty DW<->CR"]) == methods - {"template (MPE)", "template (posterior)"}
    for key, per_method in results.items():
        for method, metric in per_method.items():
            value = metric["auroc"] if key.startswith("novelty") else metric["macro"]
            assert 0.0 <= value <= 1.0, (key, method)
    # the template model learns the floors' structure: better than the class prior
    for method in ("template (map BP)", "template (prior mix)", "template (posterior)"):
        assert results["random_mask"][method]["overall"] > results["random_mask"]["majority"]["overall"]
    for method in ("template (map BP)", "template (prior mix)"):
        assert results["novelty DW<->CR"][method]["auroc"] > 0.75
    confusion = np.array(results["rooms"]["pairwise MRF"]["confusion"])
    assert confusion.shape == (4, 4) and confusion.sum() == sum(results["rooms"]["pairwise MRF"]["counts"].values())
    text = format_report(report)
    assert "thesis4 | cross-building | random_mask" in text and "novelty AUROC" in text and "pairwise MRF" in text
    assert "thesis4 | cross-building | graphspn_noisy 6 corrupted" in text
    assert "neighbour-set oracle" in text and set(report.ceilings) == {"Stockholm", "Freiburg"}
    assert all(0.0 <= c["overall"] <= 1.0 for c in report.ceilings.values())
    write_json([report], tmp_path / "report.json")
    data = json.loads((tmp_path / "report.json").read_text())
    assert set(data) == {"thesis4"} and set(data["thesis4"]["folds"]) == {"Freiburg->Stockholm", "Stockholm->Freiburg"}
    assert data["thesis4"]["settings"]["model"]["partitions"] == 6
    assert data["thesis4"]["settings"]["data"] == {"name": "thesis4", "categories": "thesis4", "drop_unknown": True,
                                                   "largest_component": False}
    with pytest.raises(EvaluationError, match="cold10"):  # maps of another data setting
        run_evaluation(synthetic_maps, training, settings, progress=False, data=DATA_SETTINGS["cold10"])


def test_cold_evaluation_maps(cold_dir: Path) -> None:
    maps = load_cold_eval_maps(cold_dir, load_category_set("thesis4"))
    assert len(maps) == 68 and {m.building for m in maps} == {"Stockholm", "Freiburg"}
    assert {m.floor for m in maps if m.building == "Stockholm"} == {"floor4", "floor5", "floor6", "floor7"}
    for m in maps[:5]:
        assert not m.topo_map.arrays().placeholder.any() and np.all(m.truth >= 0)
        assert m.rooms.shape == m.truth.shape
        for room in np.unique(m.rooms):  # a room holds one class
            assert np.unique(m.truth[m.rooms == room]).size == 1
    assert len(make_splits("floors", maps)) == 4
    with_unknown = DATA_SETTINGS["thesis4+UN"].load(cold_dir)
    assert with_unknown[0].categories == ("DW", "CR", "1PO", "2PO", "UN")
    assert sum(len(m.truth) for m in with_unknown) > sum(len(m.truth) for m in maps)
    for m in DATA_SETTINGS["cold10"].load(cold_dir):
        assert len(m.topo_map.connected_components()) == 1 and np.all(m.truth >= 0) and len(m.categories) == 10


def _fast_settings(path: Path) -> Path:
    path.write_text(yaml.safe_dump({"data": {"categories": "thesis4"}, "model": FAST_MODEL}))
    return path


def test_train_command_on_cold(cold_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "model.tspn"
    code = main(["train", "--cold", str(cold_dir), "--building", "Freiburg", "--out", str(out),
                 "--config", str(_fast_settings(tmp_path / "fast.yaml")), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    assert "26 maps" in capsys.readouterr().out
    model = TemplateModel.load(out)
    assert model.categories == ("DW", "CR", "1PO", "2PO") and model.calibration.reference.size == 26


def test_train_command_errors(tmp_path: Path, capsys) -> None:
    assert main(["train", "--out", str(tmp_path / "m.tspn")]) == 2
    assert "no training maps" in capsys.readouterr().err
    assert main(["train", str(tmp_path / "nothing"), "--out", str(tmp_path / "m.tspn")]) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: {partitons: 3}\n")
    assert main(["train", "--out", str(tmp_path / "m.tspn"), "--config", str(bad)]) == 1
    assert "partitons" in capsys.readouterr().err


def test_eval_command_on_cold(cold_dir: Path, tmp_path: Path, capsys) -> None:
    code = main(["eval", "--cold", str(cold_dir), "--groups", "cross-building", "--protocols", "random_mask,novelty",
                 "--data", "thesis4", "--config", str(_fast_settings(tmp_path / "fast.yaml")),
                 "--json", str(tmp_path / "r.json"), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "thesis4 | cross-building | random_mask" in out and "1PO<->2PO" in out
    assert set(json.loads((tmp_path / "r.json").read_text())["thesis4"]["groups"]) == {"cross-building"}


def test_default_config_trains(synthetic_maps) -> None:
    """The shipped defaults train (isolated places are absent here and simply left out)."""
    config = TemplateConfig(fit=FitConfig(method="soft_em", epochs=2, progress=False), train_partitions=2)
    model = TemplateModel.train([m.topo_map for m in synthetic_maps[:2]], config, progress=False)
    assert "isolated" not in model.config.templates and model.config.partitions == 40


def test_run_evaluation_can_include_the_place_grid(synthetic_maps) -> None:
    from topo_spn.models.place_grid.model import PlaceGridConfig
    from topo_spn.spn.learning import FitConfig

    torch.set_num_threads(1)
    training = TrainingSettings.from_dict({"model": FAST_MODEL})
    settings = EvalSettings(groups=("cross-building",), protocols=("random_mask",), mask_repeats=1)
    grid = PlaceGridConfig(fit=FitConfig(method="soft_em", epochs=5, progress=False))
    report = run_evaluation(synthetic_maps, training, settings, progress=False, place_grid=grid)
    per_method = report.groups["cross-building"]["random_mask"]
    assert "place grid SPN" in per_method
    assert 0.0 <= per_method["place grid SPN"]["macro"] <= 1.0
