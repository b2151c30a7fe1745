"""The mapper's places get a place classifier's likelihoods as evidence, in the map's categories."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from topo_spn.classifier.model import ClassifierConfig, PlaceClassifier
from topo_spn.classifier.samples import place_samples
from topo_spn.classifier.scan import RayEnd, cast_scans
from topo_spn.data.grid import OccupancyGrid
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.mapping.classifier_evidence import ClassifierEvidence, ClassifierEvidenceError

THESIS4 = load_category_set("thesis4")
FAST = ClassifierConfig(epochs=60, scales=(1.0,), calibration_folds=2)


@pytest.fixture(scope="module")
def classifier() -> PlaceClassifier:
    torch.set_num_threads(1)
    return PlaceClassifier.train(place_samples(generate_floors(3, seed=1), THESIS4), FAST, category_set="thesis4")


def test_map_categories_take_the_classifiers_columns_of_the_same_names(classifier) -> None:
    assert classifier.categories == ("DW", "CR", "1PO", "2PO", "UN")  # UN kept as a class
    evidence = ClassifierEvidence.for_categories(classifier, ("CR", "DW", "1PO", "2PO"))
    np.testing.assert_array_equal(evidence.columns, [1, 0, 2, 3])
    grid = OccupancyGrid(np.zeros((100, 100), dtype=np.int8), 0.05, 0.0, 0.0)
    grid.data[0, :] = grid.data[-1, :] = grid.data[:, 0] = grid.data[:, -1] = 100
    rows = evidence.evidence(grid, np.array([[2.5, 2.5], [1.0, 4.0]]), np.array([False, False]))
    full = classifier.likelihoods(cast_scans(grid, np.array([[2.5, 2.5], [1.0, 4.0]]), classifier.config.scan))
    expected = full[:, [1, 0, 2, 3]]
    np.testing.assert_allclose(rows, expected / expected.max(axis=1, keepdims=True))
    with pytest.raises(ClassifierEvidenceError, match="KT"):
        ClassifierEvidence.for_categories(classifier, ("DW", "KT"))


def test_placeholders_facing_unknown_space_get_no_evidence_visited_places_always_do(classifier) -> None:
    evidence = ClassifierEvidence.for_categories(classifier, ("DW", "CR", "1PO", "2PO"), max_unknown_share=0.1)
    data = np.zeros((100, 100), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, 40] = 100  # a closed room west of x = 2 m
    data[:, 70:] = -1  # unexplored beyond x = 3.5 m
    grid = OccupancyGrid(data, 0.05, 0.0, 0.0)
    shares = (cast_scans(grid, np.array([[1.0, 2.5], [2.8, 2.5], [0.6, 0.6]])).ends == RayEnd.UNKNOWN).mean(axis=1)
    assert shares[0] == 0 and shares[1] > 0.3 and shares[2] == 0
    topo_map = TopoMap(("DW", "CR", "1PO", "2PO"))
    topo_map.add_place(Place(1, 1.0, 2.5))  # visited, in the closed room
    topo_map.add_place(Place(2, 2.8, 2.5, placeholder=True))  # at the frontier
    topo_map.add_place(Place(3, 0.6, 0.6, placeholder=True))  # in the room's corner
    assert evidence.label(topo_map, grid, [1, 2, 3]) == 2
    assert topo_map.places[1].evidence is not None and topo_map.places[2].evidence is None
    assert topo_map.places[3].evidence is not None and topo_map.places[3].evidence.max() == pytest.approx(1.0)
    assert evidence.label(topo_map, grid, [1, 2, 3]) == 0  # nothing changed: nothing to publish
