"""The classifier-evidence protocol on synthetic floors: it runs, its numbers agree with
the classifier's own API, and only visited places get evidence."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from topo_spn.classifier import ClassifierConfig, place_likelihoods
from topo_spn.classifier.evaluation import ClassifierScores
from topo_spn.data.synth import generate_floors
from topo_spn.evaluation.classifier_protocol import (
    METHODS,
    SUBSETS,
    FoldModels,
    ScannedMap,
    classifier_evidence,
    format_classifier_report,
    run_classifier_evaluation,
)
from topo_spn.evaluation.data import EvalMap, as_places
from topo_spn.evaluation.splits import make_splits
from topo_spn.graph.categories import load_category_set
from topo_spn.models.map_evidence import labels
from topo_spn.models.template.config import DataSettings, TemplateConfig, TrainingSettings
from topo_spn.spn.learning import FitConfig

FAST_TEMPLATE = TemplateConfig(train_partitions=3, partitions=6, fit=FitConfig(method="soft_em", epochs=8, progress=False))
FAST_CLASSIFIER = ClassifierConfig(epochs=60, scales=(0.9, 1.0, 1.1))
TRAINING = TrainingSettings(DataSettings("thesis4", drop_unknown=False), FAST_TEMPLATE)


@pytest.fixture(scope="module")
def scanned_maps() -> list[ScannedMap]:
    """Six synthetic floors, UN kept, as two 'buildings' of three floors each."""
    torch.set_num_threads(1)
    category_set = load_category_set("thesis4")
    maps = []
    for i, seq in enumerate(generate_floors(6, seed=5)):
        topo_map = as_places(category_set.apply(seq.topo_map, drop_unknown=False))
        rooms = np.arange(len(topo_map)) // 4  # stand-in rooms: the protocol does not use them
        building = "Stockholm" if i < 3 else "Freiburg"
        eval_map = EvalMap(seq.name, building, f"floor{i % 3}", topo_map, labels(topo_map, topo_map.categories), rooms)
        maps.append(ScannedMap(eval_map, seq))
    return maps


@pytest.fixture(scope="module")
def fold(scanned_maps):
    split = make_splits("cross-building", [m.eval_map for m in scanned_maps])[0]
    by_name = {m.eval_map.name: m for m in scanned_maps}
    models = FoldModels.train([by_name[m.name] for m in split.train], TRAINING, FAST_CLASSIFIER, progress=False)
    return models, [by_name[m.name] for m in split.test]


def test_only_visited_places_get_the_classifiers_likelihoods(fold):
    models, test = fold
    m = test[0]
    lam = classifier_evidence(models.classifier, m)
    grid = m.sequence.grid
    visited = m.visited
    assert 0 < visited.sum() < visited.size  # the synthetic floors have placeholders
    expected = place_likelihoods(models.classifier, grid.data, grid.resolution, (grid.origin_x, grid.origin_y),
                                 m.eval_map.topo_map.arrays().positions[visited])
    np.testing.assert_array_equal(lam[visited], expected)
    assert (lam[~visited] == 1).all()


def test_the_protocol_scores_every_method_and_the_classifier_alone_is_its_argmax(scanned_maps, fold):
    report = run_classifier_evaluation(scanned_maps, TRAINING, FAST_CLASSIFIER, progress=False)
    assert set(report.folds) == {"Freiburg->Stockholm", "Stockholm->Freiburg"}
    for subsets in [*report.folds.values(), *report.groups.values()]:
        assert set(subsets) == set(SUBSETS)
        for methods in subsets.values():
            assert set(methods) == set(METHODS)
            for s in methods.values():
                assert 0 <= s.accuracy.overall <= 1 and 0 <= s.ece <= 1 and s.nll > 0
    # The fold "Freiburg->Stockholm" is the fixture's: recompute the classifier alone from the public API.
    models, test = fold
    predicted, truth = [], []
    for m in test:
        grid, visited = m.sequence.grid, m.visited
        lam = np.ones((visited.size, len(models.classifier.categories)))
        lam[visited] = place_likelihoods(models.classifier, grid.data, grid.resolution, (grid.origin_x, grid.origin_y),
                                         m.eval_map.topo_map.arrays().positions[visited])
        keep = m.eval_map.truth >= 0
        predicted.append((lam * models.classifier.prior).argmax(axis=1)[keep])
        truth.append(m.eval_map.truth[keep])
    accuracy = float(np.mean(np.concatenate(predicted) == np.concatenate(truth)))
    scores: ClassifierScores = report.folds["Freiburg->Stockholm"]["all labelled"]["classifier"]
    assert scores.accuracy.overall == pytest.approx(accuracy)
    # Pooled over both directions: as many places as the two folds together.
    pooled = report.groups["cross-building"]["visited"]["template (map BP)"].accuracy.counts
    per_fold = [f["visited"]["template (map BP)"].accuracy.counts for f in report.folds.values()]
    assert sum(pooled.values()) == sum(sum(c.values()) for c in per_fold)
    text = format_classifier_report(report)
    assert "group cross-building | classifier evidence, visited places" in text and "pairwise MRF" in text


def test_the_prior_mix_row_is_the_instance_spns_prior_mixture(fold):
    """The row is the instance SPN's mixture with prior weights under the classifier's evidence
    (its query, asked directly here), not map BP's beliefs."""
    models, test = fold
    m = test[0]
    lam = classifier_evidence(models.classifier, m)
    posteriors = models.posteriors(m)
    topo_map = m.eval_map.topo_map
    spn = models.template.instance(topo_map)
    expected = spn.query(torch.from_numpy(lam).to(torch.float32)[None], "prior").marginals[0].double().numpy()
    np.testing.assert_allclose(posteriors["template (prior mix)"], expected, atol=1e-6)
    assert not np.allclose(posteriors["template (prior mix)"], posteriors["template (map BP)"], atol=1e-3)
