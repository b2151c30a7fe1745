"""PlaceGridModel on synthetic office floors: training, files, completion, novelty, and the
rotation-invariant SPN (a map turned by any of the k angles keeps its likelihood and
completion, where the plain grid SPN degrades)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.map_evidence import CategoryMismatchError
from topo_spn.models.place_grid.model import (
    PlaceGridConfig,
    PlaceGridError,
    PlaceGridModel,
    PlaceGridSettings,
    default_settings_path,
)
from topo_spn.models.place_grid.projection import project_map
from topo_spn.models.place_grid.rotation import orientation_angles, rotate_map
from topo_spn.spn import FitConfig, SPNFormatError, SPNShape

CLASSES = ("DW", "CR", "1PO", "2PO")
CONFIG = PlaceGridConfig(
    structure=SPNShape(depth=3, num_decompositions=3, num_sums=6, num_input_mixtures=4),
    fit=FitConfig(method="soft_em", epochs=15, smoothing=0.1, progress=False),
)


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread() -> Iterator[None]:
    """The grid SPN's tensors are small: on a shared 2-core machine torch's intra-op threads
    made training 14x slower than one thread. Restored after the module."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def office_floor(rng: np.random.Generator) -> TopoMap:
    """A corridor along y with offices on both sides, each behind a doorway: small offices
    are 2 x 2 places, large ones 3 x 3; places 1 m apart with jitter, random offset."""
    topo_map = TopoMap(CLASSES)
    places: list[tuple[float, float, str]] = []
    length = int(rng.integers(12, 19))
    places += [(0.0, float(y), "CR") for y in range(length)]
    for side in (-1, 1):
        y = float(rng.integers(0, 2))
        while y + 3 < length:
            size = 2 if rng.random() < 0.5 else 3
            places.append((side * 1.0, y + 1, "DW"))
            places += [
                (side * (2.0 + dx), y + dy, "1PO" if size == 2 else "2PO") for dx in range(size) for dy in range(size)
            ]
            y += size + 1
    offset = rng.uniform(-50, 50, 2)
    for i, (x, y, category) in enumerate(places):
        jitter = rng.uniform(-0.15, 0.15, 2)
        topo_map.add_place(Place(i, x + jitter[0] + offset[0], y + jitter[1] + offset[1], category=category))
    return topo_map


@pytest.fixture(scope="module")
def floors() -> tuple[list[TopoMap], list[TopoMap]]:
    rng = np.random.default_rng(7)
    maps = [office_floor(rng) for _ in range(48)]
    return maps[:40], maps[40:]


@pytest.fixture(scope="module")
def model(floors: tuple[list[TopoMap], list[TopoMap]]) -> PlaceGridModel:
    return PlaceGridModel.train(floors[0], CONFIG, category_set="synthetic")


def hide(topo_map: TopoMap, fraction: float, rng: np.random.Generator) -> TopoMap:
    """A copy with the categories of a random ``fraction`` of the places removed."""
    query = topo_map.copy()
    for place in list(query.places.values()):
        if rng.random() < fraction:
            query.set_category(place.id, None)
    return query


def test_training_raises_the_likelihood_and_calibrates(model: PlaceGridModel) -> None:
    assert model.categories == CLASSES and model.states.num_states == 5
    assert len(model.history) == CONFIG.fit.epochs + 1
    assert model.history[-1] > model.history[0] + 50
    assert model.calibration.reference.size == 40


def test_training_rejects_mixed_category_sets(floors: tuple[list[TopoMap], list[TopoMap]]) -> None:
    with pytest.raises(PlaceGridError, match="categories"):
        PlaceGridModel.train([floors[0][0], TopoMap(("CR",))], CONFIG)
    with pytest.raises(PlaceGridError):
        PlaceGridModel.train([], CONFIG)


def test_save_and_load_give_the_same_answers(model: PlaceGridModel, floors, tmp_path: Path) -> None:
    path = tmp_path / "grid.tspn"
    model.save(path)
    loaded = PlaceGridModel.load(path)
    assert loaded.config == model.config and loaded.category_set == "synthetic"
    assert loaded.history == model.history
    np.testing.assert_allclose(loaded.log_likelihood(floors[1]), model.log_likelihood(floors[1]))
    query = hide(floors[1][0], 0.3, np.random.default_rng(0))
    assert loaded.infer(query).most_likely == model.infer(query).most_likely
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(SPNFormatError):
        PlaceGridModel.load(path)


def test_infer_fills_in_the_hidden_places(model: PlaceGridModel, floors) -> None:
    rng = np.random.default_rng(1)
    correct = total = 0
    for truth in floors[1]:
        query = hide(truth, 0.3, rng)
        result = model.infer(query)
        n = len(query)
        assert result.probabilities.shape == (n, 4) and result.covered.shape == (n,)
        np.testing.assert_allclose(result.probabilities.sum(axis=1), 1.0)
        completed = result.completed(query)
        for place, name, covered in zip(query.places.values(), result.most_likely, result.covered):
            if place.category is not None:
                assert name == place.category  # observed places keep their class
            elif covered:
                total += 1
                correct += completed.places[place.id].category == truth.places[place.id].category
        assert 0.0 <= result.novelty <= 1.0 and result.orientation == 0
    assert total > 50 and correct / total > 0.6


def test_infer_refuses_a_map_of_other_categories(model: PlaceGridModel, floors) -> None:
    """With the template model's error, which the inference node reports as its refusal;
    the same categories in another order are the same set."""
    truth = floors[1][0]
    subset = TopoMap(("CR", "DW"))  # the grid's states could hold it: the check is the model's categories
    subset.add_place(Place(0, 0.0, 0.0, category="CR"))
    with pytest.raises(CategoryMismatchError, match="are not the model's"):
        model.infer(subset)
    reordered = TopoMap(tuple(reversed(CLASSES)))
    for place in truth.places.values():
        reordered.add_place(Place(place.id, place.x, place.y, place.placeholder, place.category))
    for a, b, cost in truth.edges():
        reordered.add_edge(a, b, cost)
    assert model.infer(reordered).most_likely == model.infer(truth).most_likely


def test_mpe_completes_occluded_cells_better_than_chance(model: PlaceGridModel, floors) -> None:
    rng = np.random.default_rng(2)
    hits = []
    for truth in floors[1]:
        grid = project_map(truth, CONFIG.grid, model.states)
        occluded = (rng.random(grid.values.size) < 0.2) & (grid.values != model.states.empty)
        lam = grid.evidence.copy()
        lam[occluded] = 1.0
        done = model.complete_grids(lam[None])
        assert np.all(done.assignment[0][~occluded] == grid.values[~occluded])
        hits.extend(done.assignment[0][occluded] == grid.values[occluded])
    assert np.mean(hits) > 0.5  # four classes and the unknown value: chance is 0.2


def test_swapped_classes_are_less_likely(model: PlaceGridModel, floors) -> None:
    def swapped(topo_map: TopoMap, a: str, b: str) -> TopoMap:
        out = topo_map.copy()
        for place in list(out.places.values()):
            out.set_category(place.id, {a: b, b: a}.get(place.category, place.category))
        return out

    normal = model.log_likelihood(floors[1]).mean()
    for a, b in [("DW", "CR"), ("1PO", "CR")]:
        assert model.log_likelihood([swapped(m, a, b) for m in floors[1]]).mean() < normal - 10


def test_evaluation_interface_matches_infer(model: PlaceGridModel, floors) -> None:
    truth = floors[1][0]
    query = hide(truth, 0.5, np.random.default_rng(3))
    evidence = np.ones((len(query), 4))
    for i, place in enumerate(query.places.values()):
        if place.category is not None:
            evidence[i] = np.eye(4)[CLASSES.index(place.category)]
    marginals = model.marginals(query, np.stack([evidence, np.ones_like(evidence)]))
    assert marginals.shape == (2, len(query), 4)
    np.testing.assert_allclose(marginals[0], model.infer(query).probabilities, atol=1e-6)
    np.testing.assert_allclose(marginals[0], model.infer(query, evidence=evidence).probabilities, atol=1e-6)
    labels = np.array([CLASSES.index(p.category) for p in truth.places.values()])
    scores = model.novelty(truth, np.stack([labels, np.where(labels == 0, 1, np.where(labels == 1, 0, labels))]))
    assert scores.shape == (2,) and scores[1] > scores[0]  # DW <-> CR swapped is more novel


@pytest.mark.parametrize("combine", ["max", "mixture"])
def test_rotation_invariant_spn_keeps_likelihood_and_completion_under_the_k_rotations(
    model: PlaceGridModel, floors, combine: str
) -> None:
    invariant = model.with_rotation(8, combine)
    rng = np.random.default_rng(4)
    maps = floors[1][:3]
    queries = [hide(m, 0.3, rng) for m in maps]
    upright = invariant.log_likelihood(maps)
    upright_answers = [invariant.infer(q).most_likely for q in queries]
    plain_upright = model.log_likelihood(maps)
    for angle in orientation_angles(8)[1:]:
        turned = invariant.log_likelihood([rotate_map(m, angle) for m in maps])
        np.testing.assert_allclose(turned, upright, atol=1e-3)
        for query, answer in zip(queries, upright_answers):
            assert invariant.infer(rotate_map(query, angle)).most_likely == answer
        # The plain grid SPN sees the turned maps as unlike its training maps (except half
        # turns: the synthetic floors, offices on both sides of a corridor, are nearly symmetric).
        if not np.isclose(angle, np.pi):
            assert model.log_likelihood([rotate_map(m, angle) for m in maps]).mean() < plain_upright.mean() - 20


def test_config_from_dict_and_the_repository_settings() -> None:
    settings = PlaceGridSettings.from_yaml(default_settings_path())
    assert settings.data.categories == "thesis4" and settings.data.drop_unknown
    assert settings.model.grid.rows == 15 and settings.model.grid.cols == 10 and settings.model.grid.resolution == 1.5
    assert PlaceGridConfig.from_dict(settings.model.to_dict()) == settings.model
    assert PlaceGridConfig.from_dict({"orientations": 8}).orientations == 8
    for bad in ({"grids": {}}, {"grid": {"rows": 0}}, {"fit": {"method": "magic"}}, {"combine": "mean"}):
        with pytest.raises(PlaceGridError):
            PlaceGridConfig.from_dict(bad)


def test_settings_file_rejects_a_data_section_of_the_wrong_type(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text('data:\n  drop_unknown: "no"\n')  # a string, which would read as true
    with pytest.raises(PlaceGridError, match="drop_unknown a boolean"):
        PlaceGridSettings.from_yaml(bad)
    bad.write_text("data:\n  categoires: thesis4\n")
    with pytest.raises(PlaceGridError, match="categoires"):
        PlaceGridSettings.from_yaml(bad)
