"""The classifier comparison's floors-held-out protocol on synthetic floors: every floor is
scored once, by a classifier that never saw it, and single-floor buildings are skipped."""

from __future__ import annotations

import numpy as np

from topo_spn.classifier import ClassifierConfig, PlaceClassifier, place_samples
from topo_spn.classifier.compare import floors_held_out
from topo_spn.classifier.evaluation import ClassifierScores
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
