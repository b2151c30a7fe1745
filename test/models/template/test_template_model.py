"""The template model's public API: training, inference semantics, novelty, model files."""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from fixtures.example_map import example_map

from topo_spn.data.growing import growing_revisions
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.partition import partition_graph
from topo_spn.graph.templates import PlaceGraph, template_list
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.map_evidence import labels, map_evidence
from topo_spn.models.novelty import NoveltyCalibration
from topo_spn.models.superseded import Superseded
from topo_spn.models.template.config import TemplateConfig, TemplateConfigError, TrainingSettings, default_settings_path
from topo_spn.models.template.data import mirrored_rows, place_graph
from topo_spn.models.template.file import TemplateFileError
from topo_spn.models.template.instance_spn import InstanceSPN
from topo_spn.models.template.map_beliefs import MapBP
from topo_spn.models.template import model as template_model_module
from topo_spn.models.template.model import PACKING_DRIFT, TemplateModel, TemplateModelError
from topo_spn.spn.io import save_spn
from topo_spn.spn.learning import FitConfig
from topo_spn.spn.model import SPN
from topo_spn.spn.structure import SPNConfig

FAST = TemplateConfig(train_partitions=4, partitions=8, fit=FitConfig(method="soft_em", epochs=15, progress=False))


@pytest.fixture(scope="module")
def floors() -> list[TopoMap]:
    category_set = load_category_set("thesis4")
    return [category_set.apply(seq.topo_map) for seq in generate_floors(5, seed=11)]


@pytest.fixture(scope="module")
def model(floors) -> TemplateModel:
    torch.set_num_threads(1)
    return TemplateModel.train(floors[:4], FAST, category_set="thesis4", progress=False)


def test_training_fits_one_spn_per_occurring_template(model) -> None:
    # synthetic floors have no isolated place: that template is left out, the rest trained
    assert model.config.templates == ("pair_of_threes", "three", "pair", "singleton")
    assert set(model.spns) == set(model.config.templates)
    assert model.categories == ("DW", "CR", "1PO", "2PO") and model.category_set == "thesis4"
    for name, history in model.history.items():
        assert history[-1] > history[0], name  # training raised the likelihood
        assert np.all(np.diff(history) > -1e-4), name  # soft EM is monotone
    assert model.calibration.reference.size == 4


def test_mirrored_rows_weigh_each_occurrence_once() -> None:
    graph = PlaceGraph.from_edges(4, np.array([[0, 1], [1, 2], [1, 3]]))
    star = template_list(["star", "singleton"])[0]
    rows, weights = mirrored_rows(star, graph, np.array([[1, 0, 2, 3, -1]]))
    assert rows.shape == (6, 5) and np.allclose(weights, 1 / 6) and np.all(rows[:, 4] == -1)


def test_infer_clamps_observations_and_infers_the_rest(model) -> None:
    topo_map = example_map()
    result = model.infer(topo_map)
    arrays = topo_map.arrays()
    assert list(result.place_ids) == list(topo_map.places)
    np.testing.assert_allclose(result.marginals.sum(axis=1), 1.0, atol=1e-5)
    for i, place in enumerate(topo_map.places.values()):
        if place.category is not None and not place.placeholder:
            c = model.categories.index(place.category)
            assert result.marginals[i, c] == pytest.approx(1.0)  # observed: clamped
            assert result.most_likely()[i] == place.category
            assert math.isfinite(result.place_novelty[i]) and result.place_novelty[i] >= 0
        else:
            assert math.isnan(result.place_novelty[i])
    # place 5 has soft evidence favouring 1PO and no category: its marginal moves with it
    soft = list(topo_map.places).index(5)
    flipped = topo_map.copy()
    flipped.update_place(Place(5, 1.0, 2.0, evidence=np.array([0.05, 0.05, 0.3, 0.6])))
    assert model.infer(flipped).marginals[soft, 3] > result.marginals[soft, 3]
    assert math.isfinite(result.log_likelihood) and result.log_likelihood < 0
    assert 0.0 <= result.novelty <= 1.0
    assert arrays.placeholder.sum() == 2 and result.partitions == FAST.partitions


def test_map_wide_beliefs_by_default_and_partition_mixtures_on_request(model) -> None:
    topo_map = example_map()
    model.clear_cache()  # infer's BP starts where the last one stopped: start cold here
    default = model.infer(topo_map)
    prior, exact = model.infer(topo_map, mixing="prior"), model.infer(topo_map, mixing="posterior")
    lam = torch.from_numpy(model.evidence(topo_map)).to(torch.float32)[None]
    spn = model.instance(topo_map)
    np.testing.assert_allclose(default.marginals, model.map_bp(topo_map).beliefs(lam).marginals[0].double().numpy(), atol=1e-6)
    np.testing.assert_allclose(prior.marginals, spn.query(lam, "prior").marginals[0].double().numpy(), atol=1e-6)
    np.testing.assert_allclose(exact.marginals, spn.query(lam, "posterior").marginals[0].double().numpy(), atol=1e-6)
    partitions = model.infer(topo_map, beliefs="partitions")  # mixed as the config says (prior)
    np.testing.assert_allclose(partitions.marginals, prior.marginals, atol=1e-6)
    assert not np.allclose(default.marginals, prior.marginals, atol=1e-3)
    assert not np.allclose(prior.marginals, exact.marginals, atol=1e-3)
    np.testing.assert_allclose(default.marginals.sum(axis=1), 1.0, atol=1e-5)
    assert default.log_likelihood == pytest.approx(exact.log_likelihood)  # exact instance SPN either way
    np.testing.assert_array_equal(default.mpe, exact.mpe)
    with pytest.raises(TemplateConfigError, match="mixing"):
        TemplateConfig(mixing="tempered")
    with pytest.raises(TemplateConfigError, match="beliefs"):
        TemplateConfig(beliefs="loopy")


def cycle_map(categories: tuple[str, ...]) -> TopoMap:
    """A ring of 30 places cycling through ``categories``."""
    topo_map = TopoMap(categories)
    for i in range(30):
        topo_map.add_place(Place(i, float(i), 0.0, category=categories[i % len(categories)]))
    for i in range(30):
        topo_map.add_edge(i, (i + 1) % 30, 1.0)
    return topo_map


def test_template_spn_shape_follows_the_category_set() -> None:
    """max(5, C) sums and input mixtures unless set: 5 for thesis4 (+UN), 11 for cold10 + UN."""
    shape = TemplateConfig().spn
    assert shape.for_categories(4)["num_sums"] == 5 and shape.for_categories(5)["num_input_mixtures"] == 5
    assert shape.for_categories(11)["num_sums"] == 11 and shape.for_categories(11)["num_input_mixtures"] == 11
    assert replace(shape, num_sums=3).for_categories(11) == {**shape.for_categories(11), "num_sums": 3}
    maps = [cycle_map(("DW", "CR", "1PO", "2PO", "LO", "LAB", "BA", "KT", "MR", "UT"))]
    trained = TemplateModel.train(maps, replace(FAST, calibration_folds=0, templates=("pair", "singleton")), progress=False)
    assert trained.spns["pair"].config.num_sums == 10 and trained.spns["pair"].config.num_input_mixtures == 10


def test_bp_settings_are_read_from_yaml_and_checked() -> None:
    config = TemplateConfig.from_dict({"bp": {"strength": 3.0, "iterations": 5}})
    assert config.bp.strength == 3.0 and config.bp.iterations == 5 and config.bp.damping == 0.5
    with pytest.raises(TemplateConfigError, match="unknown key"):
        TemplateConfig.from_dict({"bp": {"strenght": 3.0}})
    with pytest.raises(TemplateConfigError, match="strength"):
        TemplateConfig.from_dict({"bp": {"strength": -1.0}})


def test_a_placeholder_category_is_not_an_observation(model) -> None:
    topo_map = example_map()
    as_seen = model.infer(topo_map).marginals
    topo_map.update_place(Place(6, 3.0, 0.0, placeholder=True, category="DW"))
    np.testing.assert_allclose(model.infer(topo_map).marginals, as_seen, atol=1e-6)


def test_evidence_override_and_errors(model) -> None:
    topo_map = example_map()
    n, c = len(topo_map), len(model.categories)
    everything_unknown = model.infer(topo_map, evidence=np.ones((n, c)))
    assert everything_unknown.log_likelihood == pytest.approx(0.0, abs=1e-5)
    assert math.isnan(everything_unknown.novelty) and np.all(np.isnan(everything_unknown.place_novelty))
    with pytest.raises(TemplateModelError):
        model.infer(topo_map, evidence=np.ones((n, c + 1)))
    with pytest.raises(TemplateModelError):
        model.infer(topo_map, evidence=np.zeros((n, c)))
    with pytest.raises(ValueError, match="categories"):
        model.infer(TopoMap(("DW", "CR")))


def test_empty_map_and_many_components(model, floors) -> None:
    empty = model.infer(TopoMap(model.categories))
    assert empty.marginals.shape == (0, 4) and empty.mpe.shape == (0,)
    assert empty.log_likelihood == 0.0 and math.isnan(empty.novelty)
    union = TopoMap(model.categories)
    for offset, floor in enumerate(floors[:3]):
        for p in floor.places.values():
            union.add_place(Place(p.id + 10_000 * offset, p.x, p.y, p.placeholder, p.category))
        for a, b, cost in floor.edges():
            union.add_edge(a + 10_000 * offset, b + 10_000 * offset, cost)
    union.add_place(Place(99_999, 0.0, 0.0))  # an isolated unknown place
    union.set_category(next(iter(floors[0].places)), None)  # something to infer in component 0
    result = model.infer(union)
    assert result.marginals.shape == (len(union), 4)
    np.testing.assert_allclose(result.marginals.sum(axis=1), 1.0, atol=1e-5)
    # components are independent: evidence in one changes nothing in another
    changed = union.copy()
    for pid in list(floors[2].places)[:20]:
        changed.set_category(pid + 20_000, "DW")
    other = model.infer(changed)
    first = len(floors[0])
    np.testing.assert_allclose(other.marginals[:first], result.marginals[:first], atol=1e-5)
    assert other.log_likelihood < result.log_likelihood


def test_partitions_are_cached_by_structure_not_by_categories(model) -> None:
    topo_map = example_map()
    first = model.instance(topo_map)
    topo_map.set_category(5, "1PO")  # categories change, structure does not
    assert model.instance(topo_map) is first
    topo_map.add_edge(5, 6)
    assert model.instance(topo_map) is not first
    assert model.instance(topo_map, seed=None) is not model.instance(topo_map, seed=None)


def test_swapped_classes_are_more_novel(model, floors) -> None:
    held_out = floors[4]
    truth = labels(held_out, model.categories)
    swapped = held_out.copy()
    for pid, y in zip(held_out.arrays().ids.tolist(), truth):
        if model.categories[y] in ("DW", "CR"):
            swapped.set_category(pid, "CR" if model.categories[y] == "DW" else "DW")
    real, novel = model.infer(held_out), model.infer(swapped)
    assert novel.per_place_log_likelihood < real.per_place_log_likelihood
    assert novel.novelty == pytest.approx(1.0) and novel.novelty >= real.novelty
    assert np.nanmean(novel.place_novelty) > np.nanmean(real.place_novelty)
    # a training map is one of the calibration maps: neither the most nor the least typical
    # of all of them necessarily, but strictly inside (0, 1) as ties count one half
    assert 0.0 < model.infer(floors[0]).novelty < 1.0


def test_novelty_score_is_a_mid_rank_percentile() -> None:
    calibration = NoveltyCalibration(np.array([-3.0, -1.0, -2.0, -2.0]))
    assert calibration.score(-0.5) == 0.0  # more typical than every reference map
    assert calibration.score(-4.0) == 1.0
    assert calibration.score(-2.0) == pytest.approx((1 + 0.5 * 2) / 4)
    assert calibration.score(-math.inf) == 1.0 and math.isnan(calibration.score(math.nan))
    assert math.isnan(NoveltyCalibration(np.zeros(0)).score(-1.0))


def test_save_and_load_round_trip(model, tmp_path: Path) -> None:
    path = tmp_path / "model.tspn"
    model.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["model.tspn"]  # no temporary file left
    loaded = TemplateModel.load(path)
    assert loaded.categories == model.categories and loaded.config == model.config
    np.testing.assert_array_equal(loaded.calibration.reference, model.calibration.reference)
    model.clear_cache()  # no warm start from earlier queries: the same answer exactly
    a, b = model.infer(example_map()), loaded.infer(example_map())
    np.testing.assert_allclose(a.marginals, b.marginals, atol=1e-6)
    np.testing.assert_array_equal(a.mpe, b.mpe)
    assert a.novelty == b.novelty


def test_bad_model_files_raise_a_specific_error(model, tmp_path: Path) -> None:
    with pytest.raises(TemplateFileError, match="no such model file"):
        TemplateModel.load(tmp_path / "missing.tspn")
    path = tmp_path / "model.tspn"
    model.save(path)
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    (tmp_path / "corrupt.tspn").write_bytes(bytes(data))
    with pytest.raises(TemplateFileError, match="checksum"):
        TemplateModel.load(tmp_path / "corrupt.tspn")
    (tmp_path / "text.tspn").write_text("not a model")
    with pytest.raises(TemplateFileError):
        TemplateModel.load(tmp_path / "text.tspn")
    save_spn(tmp_path / "spn.tspn", SPN(SPNConfig(num_vars=2, num_states=2)))
    with pytest.raises(TemplateFileError, match="expected 'topo_spn.template_model'"):
        TemplateModel.load(tmp_path / "spn.tspn")


def test_training_errors(floors) -> None:
    with pytest.raises(TemplateModelError):
        TemplateModel.train([], FAST, progress=False)
    other = TopoMap(("A", "B"))
    other.add_place(Place(1, 0.0, 0.0, category="A"))
    with pytest.raises(TemplateModelError, match="categories"):
        TemplateModel.train([floors[0], other], FAST, progress=False)


def test_settings_file_and_validation(tmp_path: Path) -> None:
    settings = TrainingSettings.from_yaml(default_settings_path())
    assert settings.data.categories == "thesis4" and settings.model.templates[-1] == "singleton"
    assert TemplateConfig.from_dict(settings.model.to_dict()) == settings.model
    bad = tmp_path / "bad.yaml"
    bad.write_text("model:\n  partitons: 5\n")
    with pytest.raises(TemplateConfigError, match="partitons"):
        TrainingSettings.from_yaml(bad)
    bad.write_text("model:\n  templates: [pair, three]\n")
    with pytest.raises(TemplateConfigError, match="singleton"):
        TrainingSettings.from_yaml(bad)
    bad.write_text("model:\n  partitions: 10\n  attempts: 4\n")
    with pytest.raises(TemplateConfigError, match="attempts"):
        TrainingSettings.from_yaml(bad)
    with pytest.raises(TemplateConfigError, match="hard_em|method"):
        TemplateConfig.from_dict({"fit": {"method": "sgd"}})


def test_infer_works_inside_inference_mode(model) -> None:
    topo_map = example_map()
    plain = model.infer(topo_map)
    with torch.inference_mode():
        inside = model.infer(topo_map)
    np.testing.assert_allclose(inside.marginals, plain.marginals)
    np.testing.assert_array_equal(inside.mpe, plain.mpe)


def test_a_growing_map_is_partitioned_incrementally_and_answered_as_from_scratch(model, floors) -> None:
    """Revisions growing by 1-3 places: each is partitioned from the previous one (valid exact
    covers), its instance SPN (re-using the previous revision's answers for the occurrences
    it kept) gives what one built from scratch over the same partitions gives (1e-5:
    log-likelihood, per-place novelty, MPE), and BP started from the previous revision's messages agrees with a cold
    start over the same partitions (to about BP's tolerance). Every third revision has only
    soft evidence (answered without gradients); the next one's marginals from the instance
    SPN and its ratios are still exact."""
    model.clear_cache()
    floor = floors[4]
    revisions = list(growing_revisions(floor, np.random.default_rng(2), first=len(floor) - 12))
    assert len(revisions) >= 4 and len(revisions[-1]) == len(floor)
    compared = 0
    for i, revision in enumerate(revisions):
        lam = model.evidence(revision)
        lam[np.random.default_rng(revision.revision).random(len(revision)) < 0.4] = 1.0  # unknown places
        if i % 3 == 1:
            lam = np.where(lam.sum(axis=1, keepdims=True) == 1, 0.1 + 0.8 * lam, lam)  # a classifier's likelihoods
        if i % 3 == 2:  # first asked for the instance SPN's own marginals: every gradient, right after none
            own = model.infer(revision, evidence=lam, mixing="posterior")
        result = model.infer(revision, evidence=lam)
        structure = model._structure(revision, None, 0)
        structure.partitions.check_exact_cover()
        np.testing.assert_array_equal(structure.regions, place_graph(revision).components())  # carried over, not recounted
        lam_t = torch.from_numpy(lam).to(torch.float32)[None]
        scratch = InstanceSPN(structure.partitions, model.spns, model._weights, regions=place_graph(revision).components())
        expected, expected_mpe = scratch.answer(lam_t)
        assert result.log_likelihood == pytest.approx(float(expected.log_likelihood[0]), abs=1e-5)
        observed = ~np.isnan(result.place_novelty)
        assert observed.any() == (i % 3 != 1)
        if i % 3 == 2:
            np.testing.assert_allclose(own.marginals, expected.marginals[0].double().numpy(), atol=1e-5)
        np.testing.assert_allclose(result.place_novelty[observed], expected.log_loo_ratio[0].double().numpy()[observed], atol=1e-5)
        np.testing.assert_array_equal(result.mpe, expected_mpe.assignment[0].numpy())
        cold = MapBP(structure.partitions, structure.edges, model._factors, model.config.bp).beliefs(lam_t)
        if cold.iterations < model.config.bp.iterations:  # converged (loopy BP need not)
            np.testing.assert_allclose(result.marginals, cold.marginals[0].double().numpy(), atol=5e-3)
            compared += 1
    assert structure.updates == len(revisions) - 1  # every revision after the first was incremental
    assert compared >= len(revisions) // 2


def test_a_growing_map_with_soft_evidence_gets_the_prior_mix_of_a_scratch_instance_spn(model, floors) -> None:
    """The classifier-fed robot's setting (``beliefs="partitions"``, prior mixing; README,
    "Place classifier"): over revisions growing by 1-3 places, each with a classifier's
    likelihood rows at its visited places and nothing observed, the warm, inherited
    instance SPN's prior mix equals that of one built from scratch over the same
    partitions (1e-5), and it is not BP's answer."""
    model.clear_cache()
    floor = floors[4]
    revisions = list(growing_revisions(floor, np.random.default_rng(5), first=len(floor) - 10))
    for revision in revisions:
        lam = model.evidence(revision)
        lam = np.where(lam.sum(axis=1, keepdims=True) == 1, 0.1 + 0.8 * lam, lam)  # soft rows, no place observed
        result = model.infer(revision, evidence=lam, beliefs="partitions", mixing="prior")
        structure = model._structure(revision, None, 0)
        scratch = InstanceSPN(structure.partitions, model.spns, model._weights, regions=place_graph(revision).components())
        expected = scratch.query(torch.from_numpy(lam).to(torch.float32)[None], "prior")
        np.testing.assert_allclose(result.marginals, expected.marginals[0].double().numpy(), atol=1e-5)
        assert result.log_likelihood == pytest.approx(float(expected.log_likelihood[0]), abs=1e-5)
    assert structure.updates == len(revisions) - 1  # answered on the incremental path throughout
    assert not np.allclose(result.marginals, model.infer(revisions[-1], evidence=lam).marginals, atol=1e-3)


def test_a_revision_whose_answers_its_successor_took_over_still_answers_exactly(model, floors) -> None:
    """A grown map's next revision takes over the instance SPN's gradient table instead of
    copying it; asked again, the earlier revision (still cached) answers from scratch, and
    the same as a fresh instance SPN over its partitions."""
    model.clear_cache()
    floor = floors[4]
    revisions = list(growing_revisions(floor, np.random.default_rng(7), first=len(floor) - 4))
    lams = [model.evidence(r) for r in revisions]
    for revision, lam in zip(revisions, lams):
        model.infer(revision, evidence=lam)
    earlier = model._structure(revisions[-2], None, 0)
    assert earlier.instance._memory is None  # handed to its successor
    again = model.infer(revisions[-2], evidence=lams[-2])
    lam_t = torch.from_numpy(lams[-2]).to(torch.float32)[None]
    scratch = InstanceSPN(earlier.partitions, model.spns, model._weights, regions=place_graph(revisions[-2]).components())
    expected, expected_mpe = scratch.answer(lam_t)
    assert again.log_likelihood == pytest.approx(float(expected.log_likelihood[0]), abs=1e-5)
    np.testing.assert_array_equal(again.mpe, expected_mpe.assignment[0].numpy())
    observed = ~np.isnan(again.place_novelty)  # read from the gradient table
    np.testing.assert_allclose(again.place_novelty[observed], expected.log_loo_ratio[0].double().numpy()[observed], atol=1e-5)
    latest = model.infer(revisions[-1], evidence=lams[-1])  # and the newest is unaffected
    scratch = InstanceSPN(model._structure(revisions[-1], None, 0).partitions, model.spns, model._weights,
                          regions=place_graph(revisions[-1]).components())
    assert latest.log_likelihood == pytest.approx(float(scratch.answer(torch.from_numpy(lams[-1]).to(torch.float32)[None])[0].log_likelihood[0]), abs=1e-5)


def test_bp_state_carried_across_revisions_adds_up_to_its_messages(model, floors) -> None:
    """The totals BP keeps in place from one revision to the next (dissolved occurrences'
    messages taken out, exponents re-weighed where alphas or evidence changed) equal the
    unaries plus every counted message times the exponent a fresh count gives it."""
    model.clear_cache()
    floor = floors[4]
    revisions = list(growing_revisions(floor, np.random.default_rng(5), first=len(floor) - 10))
    for revision in revisions:
        lam = model.evidence(revision)
        lam[np.random.default_rng(revision.revision + 1).random(len(revision)) < 0.4] = 1.0
        model.infer(revision, evidence=lam)
    structure = model._structure(revisions[-1], None, 0)
    assert structure.updates == len(revisions) - 1
    bp = structure.map_bp(model)
    state = bp._state
    lam_t = torch.from_numpy(lam).to(torch.float32)[None]
    clamped = torch.cat([torch.from_numpy((lam == 1).sum(axis=1) == 1) & torch.from_numpy(((lam == 0) | (lam == 1)).all(axis=1)), torch.zeros(1, dtype=torch.bool)])[None]
    expected = torch.cat([bp.log_unary, torch.zeros(1, bp.log_unary.shape[1])])[None].clone()
    for f, mu, exponent, counted in zip(bp._factors, state.log_mu, state.exponent, state.counted):
        fresh = f.exponents(clamped, torch.zeros_like(clamped), model.config.bp)[..., 0, 0]  # no soft rows here
        torch.testing.assert_close(exponent[:, counted], fresh[:, counted])
        expected.index_add_(1, f.index.flatten(), (exponent[..., None, None] * mu).flatten(1, 2))
    torch.testing.assert_close(state.total[:, :-1], expected[:, :-1], atol=1e-4, rtol=0)
    torch.testing.assert_close(state.lam, lam_t)


def test_warm_bp_recomputes_only_what_the_evidence_change_touches(model, floors) -> None:
    topo_map = floors[4]
    lam = torch.from_numpy(model.evidence(topo_map)).to(torch.float32)[None]
    lam[0, ::3] = 1.0
    bp = model.map_bp(topo_map)
    first = bp.beliefs(lam, warm=True)
    again = bp.beliefs(lam, warm=True)  # nothing changed: one pass over nothing
    assert again.iterations == 1
    torch.testing.assert_close(again.marginals, first.marginals)
    changed = lam.clone()
    changed[0, 1] = 1.0  # one more unknown place
    warm, cold = bp.beliefs(changed, warm=True), bp.beliefs(changed)
    torch.testing.assert_close(warm.marginals, cold.marginals, atol=5e-3, rtol=0)
    assert warm.iterations <= cold.iterations


def test_a_map_grown_by_many_repairs_is_repaired_from_a_fresh_partitioning_once_its_packing_drifts(model, floors) -> None:
    """Local repairs pack worse than Algorithm 1 on the whole map; once the occurrences per
    place exceed the last full partitioning's by PACKING_DRIFT, the next revision is
    repaired from a fresh partitioning of the drifted one's map (which takes its place in
    the cache), the one a map seen for the first time gets."""
    model.clear_cache()
    fresh_starts, drifted = 0, None
    templates = template_list(model.config.templates)
    for i, revision in enumerate(growing_revisions(floors[4], np.random.default_rng(4), first=15)):
        model.infer(revision)
        structure = model._cache[next(reversed(model._cache))]
        if drifted is not None and structure.updates == 0:  # a change too large for a repair: partitioned afresh itself
            assert model._cache[drifted.key] is drifted
        elif drifted is not None:
            assert structure.updates == 1, f"revision {i}: its predecessor drifted and it was not repaired from a fresh partitioning"
            refreshed = model._cache[drifted.key]
            assert refreshed is not drifted and refreshed.updates == 0 and refreshed.baseline == refreshed.density
            expected = partition_graph(place_graph(drifted_map), templates, 8, np.random.default_rng(0), 8)
            for mine, theirs in zip(refreshed.partitions.occurrences, expected.occurrences):
                np.testing.assert_array_equal(mine.places, theirs.places)
            fresh_starts += 1
        drifted, drifted_map = (structure, revision) if structure.density > structure.baseline * (1 + PACKING_DRIFT) else (None, None)
    assert fresh_starts >= 2


def test_upkeep_between_maps_does_the_next_revisions_fresh_partitioning_with_the_same_answers(model, floors) -> None:
    """``upkeep`` after each answer does a drifted map's fresh partitioning (and replays its
    evidence there) before the next revision arrives; a model never asked to do it does the
    same work in the next ``infer``. Both give identical answers, every revision; upkeep
    has nothing to do on a map that did not drift."""
    deferred, inline = copy.deepcopy(model), copy.deepcopy(model)
    deferred.clear_cache(), inline.clear_cache()
    assert not deferred.upkeep()  # nothing cached: nothing to do
    revisions = list(growing_revisions(floors[4], np.random.default_rng(4), first=15))
    worked = 0
    for revision in revisions:
        lam = deferred.evidence(revision)
        visited = ~np.all(lam == 1.0, axis=1)
        lam[visited] = np.maximum(lam[visited], np.random.default_rng(revision.revision).uniform(0.05, 0.5, (int(visited.sum()), lam.shape[1])))
        a, b = deferred.infer(revision, evidence=lam), inline.infer(revision, evidence=lam)
        np.testing.assert_array_equal(a.marginals, b.marginals)
        np.testing.assert_array_equal(a.mpe, b.mpe)
        assert a.log_likelihood == b.log_likelihood and a.per_place_log_likelihood == b.per_place_log_likelihood
        latest = deferred._cache[next(reversed(deferred._cache))]
        assert deferred.upkeep() == latest.due_for_refresh
        worked += latest.due_for_refresh
        assert not deferred._cache[latest.key].due_for_refresh and not deferred.upkeep()
    assert worked >= 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_upkeep_changes_no_answer_under_random_edits_and_repeated_maps(model, floors, seed: int) -> None:
    """Places removed, edges added and the same structure published again with other
    evidence (a classifier's refreshed likelihoods): with upkeep after every answer or
    never, every answer is identical, also a repeated map's right after an upkeep replaced
    its structure in the cache."""
    rng = np.random.default_rng(seed)
    topo_map = copy.deepcopy(floors[4])
    deferred, inline = copy.deepcopy(model), copy.deepcopy(model)
    deferred.clear_cache(), inline.clear_cache()
    worked = 0
    for _ in range(30):
        ids = list(topo_map.places)
        kind = int(rng.integers(3))
        if kind == 0 and len(ids) > 20:
            topo_map.remove_place(int(rng.choice(ids)))
        elif kind == 1:
            a, b = rng.choice(ids, 2, replace=False)
            topo_map.add_edge(int(a), int(b))
        topo_map.revision += 1
        lam = deferred.evidence(topo_map)
        if kind == 2:  # the same structure, other evidence
            lam[rng.random(len(topo_map)) < 0.3] = 1.0
        x, y = deferred.infer(topo_map, evidence=lam), inline.infer(topo_map, evidence=lam)
        np.testing.assert_array_equal(x.marginals, y.marginals)
        np.testing.assert_array_equal(x.mpe, y.mpe)
        assert x.log_likelihood == y.log_likelihood
        worked += deferred.upkeep()
    assert worked >= 3


def test_novelty_ranks_the_observed_categories_and_marginalises_soft_evidence(model, floors) -> None:
    """The calibration ranks log S / n among maps with observed categories; soft rows (a
    place classifier's likelihoods) put log S on another scale, where every map scored 0.
    With soft rows beside observed ones the measure is log S of the observed places alone
    (soft ones marginalised); a map with only soft rows needs a soft calibration."""
    topo_map = floors[4]
    one_hot = model.evidence(topo_map)
    visited = np.nonzero(~np.all(one_hot == 1.0, axis=1))[0]
    soft = np.maximum(one_hot, 0.15)
    all_soft = model.infer(topo_map, evidence=soft)  # this model has no soft calibration: no score
    assert math.isnan(all_soft.novelty) and model.soft_calibration.reference.size == 0
    assert all_soft.per_place_log_likelihood == pytest.approx(all_soft.log_likelihood / len(visited), abs=1e-9)
    mixed = one_hot.copy()
    mixed[visited[::2]] = soft[visited[::2]]  # every other visited place soft
    marginalised = one_hot.copy()
    marginalised[visited[::2]] = 1.0
    mixed_result, marginalised_result = model.infer(topo_map, evidence=mixed), model.infer(topo_map, evidence=marginalised)
    assert mixed_result.per_place_log_likelihood == pytest.approx(marginalised_result.per_place_log_likelihood, abs=1e-6)
    assert mixed_result.novelty == marginalised_result.novelty == model.calibration.score(mixed_result.per_place_log_likelihood)
    assert model.evidence_log_likelihood(topo_map) == pytest.approx(model.infer(topo_map).per_place_log_likelihood, abs=1e-6)


def test_a_soft_calibration_ranks_maps_whose_evidence_is_all_soft(floors, tmp_path) -> None:
    """Trained with a soft-evidence provider, the model ranks all-soft maps among held-out
    maps with the provider's evidence: the provider sees each fold's training and held-out
    maps (disjoint, covering every map once), and the reference survives a file round trip."""
    calls = []

    def recording(rest, held_out):  # a sharp classifier that never rules a class out
        calls.append((list(rest), list(held_out)))
        return [np.maximum(map_evidence(floors[i], floors[i].categories), 0.2) for i in held_out]

    model = TemplateModel.train(floors[:4], FAST, category_set="thesis4", progress=False, soft_evidence=recording)
    held = sorted(i for _, held_out in calls for i in held_out)
    assert held == [0, 1, 2, 3] and all(not set(rest) & set(held_out) for rest, held_out in calls)
    assert model.soft_calibration.reference.size == 4
    soft = np.maximum(model.evidence(floors[4]), 0.2)
    result = model.infer(floors[4], evidence=soft)
    assert result.novelty == model.soft_calibration.score(result.per_place_log_likelihood)
    assert 0.0 <= result.novelty <= 1.0
    path = tmp_path / "soft.tspn"
    model.save(path)
    np.testing.assert_array_equal(TemplateModel.load(path).soft_calibration.reference, model.soft_calibration.reference)


def test_inference_asked_to_stop_is_abandoned_and_the_next_query_is_unaffected(model, floors) -> None:
    """``should_stop`` is asked between the steps and before every BP update: saying yes at
    any of them raises Superseded; the next query (warm caches left by the abandoned one)
    answers exactly as a model that never saw the abandoned map."""
    topo_map = floors[3]
    lam = model.evidence(topo_map)
    lam[::4] = 1.0
    model.clear_cache()
    expected = model.infer(topo_map, evidence=lam)
    asked = []
    model.infer(topo_map, evidence=lam, should_stop=lambda: asked.append(1) and False)
    assert len(asked) >= 3  # after the partitions, after the instance SPN, every BP update
    for stop_at in range(len(asked)):
        model.clear_cache()
        calls = iter(range(len(asked) + 1))
        with pytest.raises(Superseded):
            model.infer(topo_map, evidence=lam, should_stop=lambda: next(calls) == stop_at)
        again = model.infer(topo_map, evidence=lam)
        np.testing.assert_allclose(again.marginals, expected.marginals, atol=5e-3)
        np.testing.assert_array_equal(again.mpe, expected.mpe)
        assert again.log_likelihood == pytest.approx(expected.log_likelihood, abs=1e-5)


def test_the_structure_cache_is_bounded_by_places_and_keeps_the_newest(model, floors, monkeypatch) -> None:
    """Revisions of a large growing map would each keep their state in the cache: past
    CACHE_PLACES places in all, the oldest go, but never the newest (what the next revision
    is repaired from)."""
    monkeypatch.setattr(template_model_module, "CACHE_PLACES", 2 * len(floors[4]) + 1)
    model.clear_cache()
    revisions = list(growing_revisions(floors[4], np.random.default_rng(4), first=len(floors[4]) - 6))
    for revision in revisions:
        model.infer(revision)
        assert sum(s.partitions.num_places for s in model._cache.values()) <= 2 * len(floors[4]) + 1
    assert len(model._cache) == 2
    assert model._structure(revisions[-1], None, 0).updates == len(revisions) - 1  # still repaired from the previous
    monkeypatch.setattr(template_model_module, "CACHE_PLACES", 1)
    model.infer(floors[3])
    assert len(model._cache) == 1  # the newest stays whatever the budget
