"""`topo-spn train` on synthetic bags for both methods; the files load for inference, and
the cross-fitted novelty calibration puts a new floor like the training floors mid-range."""

from __future__ import annotations

import math
import os

import pytest
import torch
from fixtures.example_map import example_map

from topo_spn.cli import main
from topo_spn.data.synth import generate_floors, write_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.models.loading import ModelLoadError, load_model
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel
from topo_spn.spn.learning import FitConfig


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    torch.set_num_threads(1)
    return write_floors(tmp_path_factory.mktemp("floors") / "f", 4, seed=7, progress=False)


@pytest.mark.parametrize("method", ["template", "place_grid"])
def test_train_writes_a_model_the_inference_node_can_load(bags, tmp_path, method, capsys):
    out = tmp_path / f"{method}.tspn"
    assert main(["train", str(bags[0].parent), "--method", method, "--out", str(out), "--no-progress"]) == 0
    assert f"{method} model on 4 maps" in capsys.readouterr().out
    model = load_model(out, method)
    beliefs = model.infer(example_map())
    assert beliefs.marginals.shape == (7, 4) and len(beliefs.mpe) == 7
    with pytest.raises(ModelLoadError, match="not a usable"):
        load_model(out, "place_grid" if method == "template" else "template")


def test_cross_fitted_calibration_scores_a_new_floor_mid_range():
    category_set = load_category_set("thesis4")
    maps = [category_set.apply(f.topo_map) for f in generate_floors(10, seed=21)]
    fit = FitConfig(method="soft_em", epochs=15, progress=False)
    crossed = TemplateModel.train(maps[:9], TemplateConfig(fit=fit, calibration_folds=3), progress=False)
    in_sample = TemplateModel.train(maps[:9], TemplateConfig(fit=fit, calibration_folds=0), progress=False)
    new = maps[9]
    assert crossed.calibration.reference.size == 9
    assert math.isfinite(crossed.infer(new).novelty)
    # Held-in likelihoods are optimistic: the same new floor looks more novel against them.
    assert in_sample.calibration.reference.mean() > crossed.calibration.reference.mean()
    assert crossed.infer(new).novelty < 0.95


def test_an_out_that_would_destroy_an_input_or_is_a_folder_is_refused_before_any_work(bags, tmp_path, capsys):
    metadata = bags[0] / "metadata.yaml"
    before = metadata.read_bytes()
    for out, reason in ((metadata, "lies in the input"), (bags[0] / "x.mcap", "lies in the input"), (tmp_path, "is a directory")):
        assert main(["train", str(bags[0].parent), "--out", str(out), "--no-progress"]) == 2
        assert reason in capsys.readouterr().err
    assert metadata.read_bytes() == before


def test_a_killed_writers_temporary_file_is_removed_by_the_next_save(tmp_path):
    """A temporary that a kill -9 left (its process is gone) is cleaned on the next save of
    the same file; one of a live writer (this process) is kept."""
    import subprocess
    import sys

    from topo_spn.spn.io import remove_stale_temporaries

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True, check=True)
    target = tmp_path / "model.tspn"
    stale = tmp_path / f".model.tspn.{dead.stdout.strip()}.abcd.tmp"
    live = tmp_path / f".model.tspn.{os.getpid()}.efgh.tmp"
    stale.write_bytes(b"partial")
    live.write_bytes(b"in progress")
    remove_stale_temporaries(target)
    assert not stale.exists() and live.exists()


def test_classifier_novelty_calibrates_maps_whose_evidence_is_the_classifiers(bags, tmp_path, capsys):
    """``--classifier-novelty``: one classifier per calibration fold, trained on the other
    floors' grids, gives each held-out floor a robot's evidence; the model ranks such maps
    among those, and keeps the labelled calibration as before."""
    out = tmp_path / "soft.tspn"
    assert main(["train", str(bags[0].parent), "--classifier-novelty", "--out", str(out), "--no-progress"]) == 0
    assert "novelty calibration (classifier evidence): per-place log-likelihood of 4 maps" in capsys.readouterr().out
    model = TemplateModel.load(out)
    assert model.soft_calibration.reference.size == 4 and model.calibration.reference.size == 4
    floor = load_category_set("thesis4").apply(generate_floors(1, seed=99)[0].topo_map)
    soft = model.evidence(floor).clip(min=0.25)  # every visited place soft, none observed
    result = model.infer(floor, evidence=soft)
    assert 0.0 <= result.novelty <= 1.0
    assert result.novelty == model.soft_calibration.score(result.per_place_log_likelihood)
