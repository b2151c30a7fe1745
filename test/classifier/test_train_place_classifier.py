"""`topo-spn train --method place_classifier` on synthetic bags: the file loads and scores
places; a settings file with an unknown key is refused before any training."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml

from topo_spn.classifier import cast_scans, load_place_classifier, place_likelihoods
from topo_spn.classifier.settings import ClassifierSettings, default_settings_path
from topo_spn.cli import main
from topo_spn.data.bags import read_sequence_bag
from topo_spn.data.synth import write_floors
from topo_spn.graph.categories import load_category_set


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    torch.set_num_threads(1)
    return write_floors(tmp_path_factory.mktemp("floors") / "f", 3, seed=7, progress=False)


@pytest.fixture
def fast_settings(tmp_path):
    """The packaged settings with fewer epochs and scales (same keys: the file stays valid)."""
    raw = yaml.safe_load(default_settings_path().read_text())
    raw["model"].update(epochs=40, scales=[1.0])
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_the_packaged_settings_are_the_classifier_defaults_with_unknown_kept():
    settings = ClassifierSettings.from_yaml(default_settings_path())
    assert settings == ClassifierSettings()
    assert settings.data.categories == "thesis4" and settings.data.drop_unknown is False


def test_train_writes_a_classifier_that_loads_and_scores_places(bags, fast_settings, tmp_path, capsys):
    def train(out):
        return main(["train", str(bags[0].parent), "--method", "place_classifier", "--config", str(fast_settings),
                     "--out", str(out), "--no-progress"])

    out = tmp_path / "classifier.tspn"
    assert train(out) == 0
    assert "place_classifier on 3 sequences" in capsys.readouterr().out
    categories = load_category_set("thesis4").categories(drop_unknown=False)
    classifier = load_place_classifier(out, categories)
    assert classifier.category_set == "thesis4" and classifier.config.epochs == 40
    seq = read_sequence_bag(bags[0])
    positions = np.array([(p.x, p.y) for p in seq.topo_map.places.values() if not p.placeholder])
    grid = seq.grid
    lam = place_likelihoods(classifier, grid.data, grid.resolution, (grid.origin_x, grid.origin_y), positions)
    assert lam.shape == (len(positions), len(categories)) and np.allclose(lam.max(axis=1), 1)
    # seeded: the same command writes the same classifier
    again = tmp_path / "again.tspn"
    assert train(again) == 0
    scans = cast_scans(grid, positions, classifier.config.scan)
    np.testing.assert_array_equal(load_place_classifier(again).likelihoods(scans), classifier.likelihoods(scans))


@pytest.mark.parametrize(("section", "key"), [("model", "epochz"), ("data", "drop_unknwn"), (None, "modle")])
def test_an_unknown_settings_key_is_refused(bags, fast_settings, tmp_path, capsys, section, key):
    raw = yaml.safe_load(fast_settings.read_text())
    (raw if section is None else raw[section])[key] = 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(raw))
    out = tmp_path / "classifier.tspn"
    code = main(["train", str(bags[0]), "--method", "place_classifier", "--config", str(bad), "--out", str(out), "--no-progress"])
    assert code == 1 and key in capsys.readouterr().err and not out.exists()


def test_an_out_inside_an_input_is_refused_for_the_classifier_too(bags, capsys):
    out = bags[0] / "classifier.tspn"
    assert main(["train", str(bags[0]), "--method", "place_classifier", "--out", str(out), "--no-progress"]) == 2
    assert "lies in the input" in capsys.readouterr().err and not out.exists()
