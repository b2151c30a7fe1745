"""The classifier comparison's protocols on synthetic floors: floors held out (every floor
scored once, by a classifier that never saw it; single-floor buildings skipped), and other
floors scored by classifiers of each building and of all of them together."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.classifier import ClassifierConfig, PlaceClassifier, PlaceSamples, place_samples
from topo_spn.classifier.compare import floors_held_out, other_floors, train_per_building
from topo_spn.classifier.evaluation import ClassifierScores, score_classifier
from topo_spn.classifier.samples import SampleError
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set

QUICK = ClassifierConfig(epochs=60, scales=(1.0,))


def test_floors_held_out_pools_each_floor_scored_by_the_other_floors() -> None:
    floors = generate_floors(4, seed=3)
    thesis4 = load_category_set("thesis4")
    samples = {"three floors": place_samples(floors[:3], thesis4), "one floor": place_samples(floors[3:], thesis4)}
    scores = floors_held_out(samples, {"quick": QUICK})
    assert list(scores) == [("quick", "three floors floors held out")]

    building = samples["three floors"]
    posteriors = np.zeros((len(building), len(building.categories)))
    for floor in range(3):
        held_out = building.groups == floor
        trained = PlaceClassifier.train(building.subset(~held_out), QUICK)
        posteriors[held_out] = trained.posteriors(building.scans.subset(held_out))
        seen_it = PlaceClassifier.train(building, QUICK).posteriors(building.scans.subset(held_out))
        assert not np.allclose(seen_it, posteriors[held_out])  # the held-out floor is really held out
    expected = ClassifierScores.of(posteriors, building.labels, building.categories)
    got = scores["quick", "three floors floors held out"]
    assert sum(got.accuracy.counts.values()) == len(building)
    assert got.accuracy.confusion == expected.accuracy.confusion
    assert np.isclose(got.nll, expected.nll) and np.isclose(got.ece, expected.ece)


def test_other_floors_trains_on_each_building_and_on_all_of_them() -> None:
    floors = generate_floors(5, seed=4)
    thesis4 = load_category_set("thesis4")
    samples = {"a": place_samples(floors[:2], thesis4), "b": place_samples(floors[2:4], thesis4)}
    target = place_samples(floors[4:], thesis4)
    candidates = {"quick": QUICK}
    scores = other_floors(samples, candidates, train_per_building(samples, candidates), target, "floor 5")
    assert list(scores) == [("quick", "a -> floor 5"), ("quick", "b -> floor 5"), ("quick", "all buildings -> floor 5")]

    joined = PlaceSamples.concatenate(samples.values())
    assert len(joined) == len(samples["a"]) + len(samples["b"])
    assert len(np.unique(joined.groups)) == 4  # two floors each, kept apart
    for name, train in (("a", samples["a"]), ("all buildings", joined)):
        expected = score_classifier(PlaceClassifier.train(train, QUICK), target)
        assert scores["quick", f"{name} -> floor 5"].accuracy.confusion == expected.accuracy.confusion
    alone, together = scores["quick", "a -> floor 5"], scores["quick", "all buildings -> floor 5"]
    assert alone.accuracy.confusion != together.accuracy.confusion


def test_concatenate_refuses_other_categories() -> None:
    floors = generate_floors(1, seed=5)
    with pytest.raises(SampleError, match="same categories"):
        PlaceSamples.concatenate([place_samples(floors, load_category_set(name)) for name in ("thesis4", "cold10")])
    with pytest.raises(SampleError, match="at least one"):
        PlaceSamples.concatenate([])
