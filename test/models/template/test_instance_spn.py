"""The instance SPN against brute-force enumeration of the mixture over partitions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from topo_spn.graph.partition import partition_graph
from topo_spn.graph.templates import PlaceGraph, template_list
from topo_spn.models.template import instance_spn
from topo_spn.models.template.factor import TemplateFactor
from topo_spn.models.template.instance_spn import InstanceSPN
from topo_spn.models.template.pattern_memo import PatternMemo
from topo_spn.spn.model import SPN
from topo_spn.spn.structure import SPNConfig

C = 3
NAMES = ["pair_of_threes", "star", "three", "pair", "singleton"]


def small_graph() -> PlaceGraph:
    """Seven places: a path with a branch and a triangle, plus an isolated place (2 components)."""
    return PlaceGraph.from_edges(8, np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [2, 5], [1, 6]]))


def template_spns(names: list[str], seed: int = 0) -> dict[str, SPN]:
    spns = {}
    for i, t in enumerate(template_list(names)):
        spn = SPN(SPNConfig(num_vars=t.size, num_states=C, num_sums=3, num_input_mixtures=3, seed=seed + i)).double()
        spns[t.name] = spn
    return spns


def brute_force_probability(parts, spns: dict[str, SPN], x: tuple[int, ...]) -> float:
    """P(x) = 1/K sum_k prod_g S_T(g)(x_g), occurrence by occurrence in plain Python."""
    total = 0.0
    for k in range(parts.num_partitions):
        product = 1.0
        for occ in parts.occurrences:
            for places in occ.places[occ.partition == k]:
                lam = torch.ones(1, occ.template.size, C, dtype=torch.float64)
                for slot, v in enumerate(places):
                    if v >= 0:
                        lam[0, slot] = 0.0
                        lam[0, slot, x[v]] = 1.0
                product *= math.exp(float(spns[occ.template.name].log_likelihood(lam).detach()[0]))
        total += product
    return total / parts.num_partitions


def one_hot(x: tuple[int, ...]) -> torch.Tensor:
    return torch.nn.functional.one_hot(torch.tensor(x), C).double()[None]


@pytest.fixture(scope="module")
def setup():
    graph = small_graph()
    parts = partition_graph(graph, template_list(NAMES), 4, np.random.default_rng(2))
    spns = template_spns(NAMES)
    spn = InstanceSPN(parts, spns)
    states = list(itertools.product(range(C), repeat=graph.num_places))
    lam = torch.cat([one_hot(x) for x in states])
    joint = spn.log_likelihood(lam).exp()
    return graph, parts, spns, spn, states, joint


def test_valid_by_construction(setup) -> None:
    """Complete and decomposable: every template SPN is (engine), and each partition's
    occurrences have disjoint scopes covering every place, so all root children share the scope."""
    graph, parts, *_ = setup
    parts.check_exact_cover()
    for k in range(parts.num_partitions):
        scopes = [set(p[p >= 0].tolist()) for occ in parts.occurrences for p in occ.places[occ.partition == k]]
        assert sum(len(s) for s in scopes) == graph.num_places  # disjoint ...
        assert set().union(*scopes) == set(range(graph.num_places))  # ... and covering
    sizes = {occ.template.name for occ in parts.occurrences if len(occ)}
    assert {"pair_of_threes", "singleton"} <= sizes or "star" in sizes


def test_joint_sums_to_one_and_matches_enumeration(setup) -> None:
    graph, parts, spns, spn, states, joint = setup
    assert float(joint.sum()) == pytest.approx(1.0, abs=1e-9)
    ones = torch.ones(1, graph.num_places, C, dtype=torch.float64)
    assert float(spn.log_likelihood(ones)[0]) == pytest.approx(0.0, abs=1e-9)
    rng = np.random.default_rng(0)
    for i in rng.choice(len(states), size=5, replace=False):
        assert float(joint[i]) == pytest.approx(brute_force_probability(parts, spns, states[i]), rel=1e-9)


def test_marginals_likelihood_and_loo_match_enumeration(setup) -> None:
    graph, parts, spns, spn, states, joint = setup
    table = np.array(states)
    rng = np.random.default_rng(1)
    lam = torch.ones(1, graph.num_places, C, dtype=torch.float64)
    lam[0, 0] = torch.tensor([0.0, 1.0, 0.0])  # observed
    lam[0, 4] = torch.tensor([0.0, 0.0, 1.0])  # observed
    lam[0, 5] = torch.tensor(rng.random(C))  # soft evidence
    weight = torch.ones(len(states), dtype=torch.float64)
    for v in range(graph.num_places):
        weight = weight * lam[0, v, torch.from_numpy(table[:, v])]
    evidence_mass = float((joint * weight).sum())
    result = spn.query(lam)
    assert float(result.log_likelihood[0]) == pytest.approx(math.log(evidence_mass), rel=1e-9)
    for v in range(graph.num_places):
        for c in range(C):
            exact = float((joint * weight)[torch.from_numpy(table[:, v] == c)].sum()) / evidence_mass
            assert float(result.marginals[0, v, c]) == pytest.approx(exact, abs=1e-9)
        # -log P(e_v | rest): zero for unobserved places, positive for clamped and soft ones
        expected = math.log(float((joint * weight_without(lam, table, v)).sum()) / evidence_mass)
        assert float(result.log_loo_ratio[0, v]) == pytest.approx(expected, abs=1e-9)
        assert (expected > 1e-6) == (v in (0, 4, 5))


def weight_without(lam: torch.Tensor, table: np.ndarray, left_out: int) -> torch.Tensor:
    weight = torch.ones(table.shape[0], dtype=torch.float64)
    for v in range(table.shape[1]):
        if v != left_out:
            weight = weight * lam[0, v, torch.from_numpy(table[:, v])]
    return weight


def test_mpe_is_the_max_product_argmax(setup) -> None:
    """The decoded assignment attains the MPE value, and no full assignment has a higher
    max-product value (thesis MPE: argmax over places and hidden variables)."""
    graph, parts, spns, spn, states, joint = setup
    lam = torch.ones(1, graph.num_places, C, dtype=torch.float64)
    lam[0, 2] = torch.tensor([1.0, 0.0, 0.0])
    result = spn.mpe(lam)
    x = tuple(result.assignment[0].tolist())
    assert x[2] == 0
    full = torch.cat([one_hot(s) for s in states if s[2] == 0])
    values = spn.mpe(full).log_value
    assert float(spn.mpe(one_hot(x)).log_value[0]) == pytest.approx(float(result.log_value[0]), abs=1e-9)
    assert float(values.max()) == pytest.approx(float(result.log_value[0]), abs=1e-9)


def test_partition_products_match_enumeration(setup) -> None:
    graph, parts, spns, spn, states, joint = setup
    for i in (0, 1234, 5000):
        log_products = spn.partition_log_values(one_hot(states[i]))[0]
        for k in range(parts.num_partitions):
            single = type(parts)(parts.num_places, 1, tuple(
                type(o)(o.template, np.zeros(int((o.partition == k).sum()), dtype=np.int64), o.places[o.partition == k])
                for o in parts.occurrences
            ))
            assert float(log_products[k]) == pytest.approx(math.log(brute_force_probability(single, spns, states[i])), abs=1e-9)


def test_prior_mixing_averages_the_partitions_marginals(setup) -> None:
    graph, parts, spns, spn, states, joint = setup
    table = np.array(states)
    lam = torch.ones(1, graph.num_places, C, dtype=torch.float64)
    lam[0, 1] = torch.tensor([0.0, 0.0, 1.0])
    lam[0, 3] = torch.tensor([0.2, 0.5, 0.3])
    weight = torch.ones(len(states), dtype=torch.float64)
    for v in range(graph.num_places):
        weight = weight * lam[0, v, torch.from_numpy(table[:, v])]
    per_partition = spn.partition_log_values(torch.cat([one_hot(s) for s in states])).exp()  # [states, K]
    expected = np.zeros((graph.num_places, C))
    for k in range(parts.num_partitions):
        posterior = per_partition[:, k] * weight
        posterior = posterior / posterior.sum()
        for v in range(graph.num_places):
            expected[v] += np.bincount(table[:, v], weights=posterior.numpy(), minlength=C) / parts.num_partitions
    prior = spn.query(lam, mixing="prior")
    np.testing.assert_allclose(prior.marginals[0].numpy(), expected, atol=1e-9)
    exact = spn.query(lam)
    assert float(prior.log_likelihood[0]) == pytest.approx(float(exact.log_likelihood[0]))
    np.testing.assert_allclose(prior.log_loo_ratio.numpy(), exact.log_loo_ratio.numpy())
    with pytest.raises(ValueError, match="mixing"):
        spn.query(lam, mixing="tempered")


def test_regions_multiply_independent_mixtures(setup) -> None:
    """With regions (here the two connected components), S = prod_r 1/K sum_k prod_{g in r}."""
    graph, parts, spns, _, states, _ = setup
    regions = graph.components()
    assert regions.max() == 1  # the path/triangle part and the isolated place 7
    spn = InstanceSPN(parts, spns, regions=regions)
    for i in (7, 4321):
        x = states[i]
        expected = 1.0
        for r in range(2):
            mixture = 0.0
            for k in range(parts.num_partitions):
                product = 1.0
                for occ in parts.occurrences:
                    for places in occ.places[(occ.partition == k) & (regions[occ.places[:, 0]] == r)]:
                        lam = torch.ones(1, occ.template.size, C, dtype=torch.float64)
                        for slot, v in enumerate(places):
                            if v >= 0:
                                lam[0, slot] = 0.0
                                lam[0, slot, x[v]] = 1.0
                        product *= math.exp(float(spns[occ.template.name].log_likelihood(lam).detach()[0]))
                mixture += product / parts.num_partitions
            expected *= mixture
        assert float(spn.log_likelihood(one_hot(x))[0]) == pytest.approx(math.log(expected), abs=1e-9)
    total = spn.log_likelihood(torch.cat([one_hot(s) for s in states])).exp().sum()
    assert float(total) == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ValueError, match="crosses regions"):
        InstanceSPN(parts, spns, regions=np.arange(graph.num_places))


@pytest.mark.parametrize("tabulated", [False, True], ids=["SPN passes", "joint tables"])
def test_warm_answers_with_pattern_memos_equal_cold_answers(setup, tabulated: bool) -> None:
    """A sequence of one-row queries, each changing a few places (observed, unknown, soft),
    answered warm (re-using unchanged occurrences) with pattern memos, some without
    gradients, gives what a fresh instance without either gives (the log-likelihood and
    MPE always; marginals and ratios when asked for gradients, also right after queries
    without them, NaN otherwise); soft patterns are never remembered."""
    graph, parts, spns, _, _, _ = setup
    memos = {name: PatternMemo(C) for name in spns}
    factors = {name: TemplateFactor.of(spn) for name, spn in spns.items()} if tabulated else None
    warm = InstanceSPN(parts, spns, regions=graph.components(), memos=memos, factors=factors)
    cold = InstanceSPN(parts, spns, regions=graph.components())
    rng = np.random.default_rng(5)
    lam = torch.ones(1, graph.num_places, C, dtype=torch.float64)
    for step, gradients in enumerate([True, False, False, True, False, True, True, False, True, False, False, True]):
        for v in rng.choice(graph.num_places, size=2, replace=False):
            kind = rng.integers(3)
            lam[0, v] = 1.0 if kind == 0 else (torch.nn.functional.one_hot(torch.tensor(int(rng.integers(C))), C).double() if kind == 1 else torch.from_numpy(rng.random(C) + 0.1))
        query, mpe = warm.answer(lam, warm=True, gradients=gradients)
        expected_query, expected_mpe = cold.answer(lam)
        torch.testing.assert_close(query.log_likelihood, expected_query.log_likelihood, atol=1e-9, rtol=0)
        if gradients:
            torch.testing.assert_close(query.marginals, expected_query.marginals, atol=1e-9, rtol=0)
            torch.testing.assert_close(query.log_loo_ratio, expected_query.log_loo_ratio, atol=1e-9, rtol=0)
        else:
            assert bool(query.marginals.isnan().all()) and bool(query.log_loo_ratio.isnan().all())
        assert torch.equal(mpe.assignment, expected_mpe.assignment), f"step {step}"
        torch.testing.assert_close(mpe.log_value, expected_mpe.log_value, atol=1e-9, rtol=0)
    remembered = [memo for memo in memos.values() if memo.answers is not None]
    assert remembered, "the discrete patterns were remembered"
    for memo in remembered:
        assert bool((memo.keys >= 0).all()) and memo.keys.unique().numel() == memo.keys.numel()
        size = memo.answers.jacobian.shape[1]
        assert int(memo.keys_of(torch.full((1, size), C + 1))[0]) == -1  # a slot with soft evidence
        assert int(memo.keys_of(torch.full((1, size), C))[0]) == sum(C * (C + 1) ** s for s in range(size))


def test_an_inherited_instance_reuses_the_kept_occurrences(setup) -> None:
    """An instance over the same partitions that inherits from another (every occurrence
    kept) answers a warm query without evaluating any template SPN, and as a cold one."""
    graph, parts, spns, _, _, _ = setup
    lam = torch.ones(1, graph.num_places, C, dtype=torch.float64)
    lam[0, :4] = torch.eye(C, dtype=torch.float64)[[0, 1, 2, 0]]
    first = InstanceSPN(parts, spns)
    first.answer(lam)
    second = InstanceSPN(parts, spns)
    second.inherit(first, [np.arange(len(o)) for o in parts.occurrences], np.arange(graph.num_places))
    for group in second._groups:  # a template SPN evaluated now would fail loudly
        object.__setattr__(group, "spn", None)
    query, mpe = second.answer(lam, warm=True)
    expected_query, expected_mpe = InstanceSPN(parts, spns).answer(lam)
    torch.testing.assert_close(query.marginals, expected_query.marginals)
    assert torch.equal(mpe.assignment, expected_mpe.assignment)


@pytest.mark.parametrize("floor", [0.0, 2.0], ids=["tables alone", "every value below the floor"])
def test_tabulated_templates_answer_as_their_spns(setup, monkeypatch: pytest.MonkeyPatch, floor: float) -> None:
    """Templates of several places answer from their joint tables (values and gradients by
    slot sums, the MPE from the log max table) as their SPN passes do, on soft evidence of any scale (likelihood rows of
    1e-60 underflow unscaled products of six slots, even in double precision) and where a
    value falls below the floor (then the SPN recomputes it; with floor 0, never)."""
    graph, parts, spns, spn, *_ = setup
    monkeypatch.setattr(instance_spn, "TABLE_VALUE_FLOOR", floor)
    tabulated = InstanceSPN(parts, spns, factors={name: TemplateFactor.of(s) for name, s in spns.items()})
    assert all(g.factor is not None for g in tabulated._groups if g.spn.num_vars > 1)
    rng = np.random.default_rng(4)
    lam = torch.from_numpy(rng.random((3, graph.num_places, C)))
    lam[1] *= 1e-60
    lam[2, :3] = torch.eye(C)[[0, 2, 1]]
    for mixing in ("posterior", "prior"):
        expected, got = spn.query(lam, mixing), tabulated.query(lam, mixing)
        torch.testing.assert_close(got.log_likelihood, expected.log_likelihood)
        torch.testing.assert_close(got.marginals, expected.marginals)
        torch.testing.assert_close(got.log_loo_ratio, expected.log_loo_ratio)
    torch.testing.assert_close(tabulated.log_likelihood(lam), spn.log_likelihood(lam))
    expected_mpe, got_mpe = spn.mpe(lam), tabulated.mpe(lam)
    assert torch.equal(got_mpe.assignment, expected_mpe.assignment)
    torch.testing.assert_close(got_mpe.log_value, expected_mpe.log_value)
