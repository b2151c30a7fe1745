"""Map-wide loopy BP with template SPNs as factors, against brute-force enumeration."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
import torch

from topo_spn.graph.partition import Occurrences, PartitionSet, partition_graph
from topo_spn.graph.templates import PlaceGraph, template_by_name, template_list
from topo_spn.models.template.factor import (
    HALVES_ENTRIES,
    SMALL_BATCH_ENTRIES,
    SMALL_TABLE_ENTRIES,
    SWEPT_ENTRIES,
    TABLE_SLOTS,
    TemplateFactor,
    prepared_table,
    table_mpe,
    table_slot_sums,
)
from topo_spn.models.template.map_beliefs import BPSettings, MapBP
from topo_spn.spn.model import SPN
from topo_spn.spn.structure import SPNConfig

C = 3


def template_spns(names: list[str]) -> dict[str, SPN]:
    return {
        t.name: SPN(SPNConfig(num_vars=t.size, num_states=C, num_sums=3, num_input_mixtures=3, seed=7 + i)).double()
        for i, t in enumerate(template_list(names))
    }


def factors(spns: dict[str, SPN], tabulate: bool | None = None) -> dict[str, TemplateFactor]:
    return {name: TemplateFactor.of(spn, tabulate=tabulate) for name, spn in spns.items()}


def occurrences(name: str, rows: list[tuple[int, list[int]]]) -> Occurrences:
    template = template_by_name(name)
    partition = np.array([k for k, _ in rows], dtype=np.int64)
    return Occurrences(template, partition, np.array([p for _, p in rows], dtype=np.int64).reshape(len(rows), template.size))


def tree_partitions() -> tuple[PartitionSet, np.ndarray]:
    """A path 0-1-2-3-4 in two partitions, {three(0,1,2), pair(3,4)} and {pair(2,3), 0, 1, 4}:
    the factor graph is a tree and every edge lies in exactly one occurrence."""
    parts = PartitionSet(
        5,
        2,
        (
            occurrences("three", [(0, [0, 1, 2])]),
            occurrences("pair", [(0, [3, 4]), (1, [2, 3])]),
            occurrences("singleton", [(1, [0]), (1, [1]), (1, [4])]),
        ),
    )
    return parts, np.array([[0, 1], [1, 2], [2, 3], [3, 4]])


_TABLES: dict[int, np.ndarray] = {}


def joint_table(spn: SPN) -> np.ndarray:
    """[C] * |T| the template SPN's joint over every full assignment (one batched pass)."""
    if id(spn) not in _TABLES:
        states = torch.tensor(list(itertools.product(range(C), repeat=spn.num_vars)))
        lam = torch.nn.functional.one_hot(states, C).double()
        _TABLES[id(spn)] = spn.log_likelihood(lam).exp().detach().numpy().reshape((C,) * spn.num_vars)
    return _TABLES[id(spn)]


def probability(spn: SPN, slots: list[int | None]) -> float:
    """P_T of the given slot states (None: a PAD slot, marginalised)."""
    table = joint_table(spn)
    return float(table[tuple(slice(None) if x is None else x for x in slots)].sum())


def slot_marginals(spn: SPN) -> np.ndarray:
    table = joint_table(spn)
    return np.stack([table.sum(axis=tuple(t for t in range(spn.num_vars) if t != s)) for s in range(spn.num_vars)])


def brute_force_joint(parts: PartitionSet, spns: dict[str, SPN], strength: float) -> np.ndarray:
    """[C] * N unnormalised P(x) = prod_v p_v(x_v) prod_g psi_g(x_g)^alpha_g without evidence,
    with p_v the geometric mean of v's slot marginals and psi_g = P_T / prod q (alpha_g = strength,
    every edge of the tree partitions being covered once)."""
    n, k = parts.num_places, parts.num_partitions
    joint = np.zeros((C,) * n)
    marginals = {name: slot_marginals(spn) for name, spn in spns.items()}
    for x in itertools.product(range(C), repeat=n):
        log_value = 0.0
        for occ in parts.occurrences:
            spn = spns[occ.template.name]
            q = marginals[occ.template.name]
            for places in occ.places:
                slots = [x[v] if v >= 0 else None for v in places]
                log_q = sum(np.log(q[s, x[v]]) for s, v in enumerate(places) if v >= 0)
                log_value += log_q / k
                if occ.template.size > 1:
                    log_value += strength * (np.log(probability(spn, slots)) - log_q)
        joint[x] = np.exp(log_value)
    return joint


@pytest.fixture(scope="module")
def tree():
    parts, edges = tree_partitions()
    spns = template_spns(["three", "pair", "singleton"])
    return parts, edges, spns, brute_force_joint(parts, spns, 1.0)


def test_bp_on_a_tree_gives_the_exact_marginals(tree) -> None:
    parts, edges, spns, joint = tree
    lam = torch.ones(1, 5, C, dtype=torch.float64)
    lam[0, 0] = torch.tensor([0.0, 1.0, 0.0])  # clamped
    lam[0, 3] = torch.tensor([0.2, 0.5, 0.9])  # soft evidence
    bp = MapBP(parts, edges, factors(spns), settings=BPSettings(strength=1.0, clamped_strength=1.0, unary_floor=0.0, tolerance=1e-10, iterations=100))
    result = bp.beliefs(lam)
    weighted = joint.copy()
    for v in range(5):
        shape = [1] * 5
        shape[v] = C
        weighted = weighted * lam[0, v].numpy().reshape(shape)
    for v in range(5):
        exact = weighted.sum(axis=tuple(t for t in range(5) if t != v))
        np.testing.assert_allclose(result.marginals[0, v].numpy(), exact / exact.sum(), atol=1e-8)
    assert result.iterations < 100


def test_pseudo_likelihood_is_the_exact_conditional_on_a_tree(tree) -> None:
    parts, edges, spns, joint = tree
    x = (2, 0, 1, 1, 0)
    bp = MapBP(parts, edges, factors(spns), settings=BPSettings(strength=1.0, clamped_strength=1.0, unary_floor=0.0))
    value = bp.pseudo_log_likelihood(torch.tensor([x]))
    for v in range(5):
        index = list(x)
        index[v] = slice(None)
        conditional = joint[tuple(index)] / joint[tuple(index)].sum()
        assert float(value[0, v]) == pytest.approx(np.log(conditional[x[v]]), abs=1e-8)


def test_every_edge_covered_once_gives_exponent_strength(tree) -> None:
    parts, edges, spns, _ = tree
    bp = MapBP(parts, edges, factors(spns), settings=BPSettings(strength=1.5))
    assert all(torch.allclose(f.alpha, torch.full_like(f.alpha, 1.5)) for f in bp._factors)


def test_exponents_average_the_inverse_coverage_of_their_edges() -> None:
    """Edge (1, 2) in two occurrences, (0, 1) and (2, 3) in one each."""
    parts = PartitionSet(
        4,
        2,
        (
            occurrences("three", [(0, [0, 1, 2]), (1, [1, 2, 3])]),
            occurrences("singleton", [(0, [3]), (1, [0])]),
        ),
    )
    bp = MapBP(parts, np.array([[0, 1], [1, 2], [2, 3]]), factors(template_spns(["three", "singleton"])), settings=BPSettings(strength=1.0))
    (threes,) = bp._factors
    np.testing.assert_allclose(threes.alpha.flatten().numpy(), [0.75, 0.75])


@pytest.mark.parametrize("tabulate", [False, True], ids=["spn passes", "joint tables"])
def test_batched_factor_messages_equal_per_occurrence_enumeration(tabulate: bool) -> None:
    """Every occurrence of every template (star: with empty slots) on a small graph, messages
    from random cavity messages, against sum over the occurrence's states; slot sums from
    the template SPNs' passes and from their joint tables."""
    graph = PlaceGraph.from_edges(8, np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [2, 5], [1, 6], [1, 7]]))
    names = ["star", "three", "pair", "singleton"]
    parts = partition_graph(graph, template_list(names), 6, np.random.default_rng(3))
    spns = template_spns(names)
    bp = MapBP(parts, graph.edges, factors(spns, tabulate))
    assert any((~f.filled).any() for f in bp._factors)  # empty slots are exercised
    assert all((f.factor.table is not None) == tabulate for f in bp._factors)
    rng = np.random.default_rng(4)
    for f in bp._factors:
        cavity = torch.from_numpy(np.log(rng.random((1, *f.index.shape, C)) + 0.05))
        messages = f.messages(cavity).exp()[0].numpy()
        q = slot_marginals(f.factor.spn)
        for g in range(f.index.shape[0]):
            filled = [s for s in range(f.index.shape[1]) if bool(f.filled[g, s])]
            for s in filled:
                expected = np.zeros(C)
                for states in itertools.product(range(C), repeat=len(filled)):
                    slots = [None] * f.index.shape[1]
                    weight = 1.0
                    for t, x in zip(filled, states):
                        slots[t] = x
                        if t != s:
                            weight *= np.exp(float(cavity[0, g, t, x])) / q[t, x]
                    expected[states[filled.index(s)]] += probability(f.factor.spn, slots) * weight / q[s, states[filled.index(s)]]
                np.testing.assert_allclose(messages[g, s], expected / expected.sum(), rtol=1e-6)


def test_fully_clamped_factors_are_skipped_without_changing_beliefs() -> None:
    graph = PlaceGraph.from_edges(6, np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]]))
    names = ["three", "pair", "singleton"]
    parts = partition_graph(graph, template_list(names), 4, np.random.default_rng(0))
    bp = MapBP(parts, graph.edges, factors(template_spns(names)), settings=BPSettings(tolerance=1e-10, iterations=200))
    lam = torch.nn.functional.one_hot(torch.tensor([[0, 1, 2, 0, 1, 2]]), C).double()
    lam[0, 4] = 1.0  # one unknown place
    skipped = bp.beliefs(lam).marginals
    everything = bp._propagate(lam, 200, skip_clamped=False).marginals
    torch.testing.assert_close(skipped, everything, atol=1e-9, rtol=0)
    torch.testing.assert_close(skipped[0, [0, 1, 2, 3, 5]], lam[0, [0, 1, 2, 3, 5]])


@pytest.mark.parametrize("bad", [{"strength": 0.0}, {"soft_strength": -1.0}, {"iterations": 0}, {"damping": 1.0}, {"tolerance": 0.0}])
def test_settings_are_checked(bad: dict) -> None:
    with pytest.raises(ValueError):
        BPSettings(**bad)


def test_exponents_move_with_the_shares_of_clamped_and_soft_places(tree) -> None:
    parts, edges, spns, _ = tree
    settings = BPSettings(strength=1.0, clamped_strength=3.0, soft_strength=0.4)
    bp = MapBP(parts, edges, factors(spns), settings=settings)
    three = next(f for f in bp._factors if f.index.shape[1] == 3)  # places 0, 1, 2
    clamped = torch.tensor([[False] * 6, [True, False, False, False, False, False], [True, True, True, False, False, False]])
    soft = torch.tensor([[True, True, True, False, False, False], [False, True, False, False, False, False], [False] * 6])
    expected = [0.4, 1.0 + 2.0 / 3.0 - 0.6 / 3.0, 3.0]  # all soft; one clamped, one soft; all clamped
    np.testing.assert_allclose(three.exponents(clamped, soft, settings).flatten().numpy(), expected, rtol=1e-6)
    no_soft = torch.zeros_like(soft)
    np.testing.assert_allclose(three.exponents(clamped, no_soft, settings).flatten().numpy(), [1.0, 1.0 + 2.0 / 3.0, 3.0], rtol=1e-6)


def test_the_unary_floor_keeps_a_class_the_templates_never_saw_possible(tree) -> None:
    """Class 2 gets no slot mass at all: without a floor its belief is zero whatever the
    evidence; with a floor f its unary is (1 - C f) p + f."""
    parts, edges, spns, _ = tree
    unseen = {
        name: replace(f, log_slot_marginals=torch.log(torch.tensor([[0.5, 0.5, 1e-30]] * f.spn.num_vars, dtype=torch.float64)))
        for name, f in factors(spns).items()
    }
    lam = torch.ones(1, 5, C, dtype=torch.float64)
    lam[0, 4] = torch.tensor([0.01, 0.01, 0.98])  # the evidence says class 2
    for floor, possible in ((0.0, False), (0.01, True)):
        bp = MapBP(parts, edges, unseen, settings=BPSettings(unary_floor=floor))
        np.testing.assert_allclose(bp.log_unary.exp()[:, 2].numpy(), floor, atol=1e-12)
        assert (float(bp.beliefs(lam).marginals[0, 4, 2]) > 0.1) == possible
    with pytest.raises(ValueError, match="unary_floor"):
        MapBP(parts, edges, factors(spns), settings=BPSettings(unary_floor=0.4))


@pytest.mark.parametrize(("size", "c"), [(2, 4), (3, 4), (3, 10), (4, 4), (5, 3), (6, 4), (8, 3)])
def test_table_slot_sums_equal_brute_force_on_every_path(size: int, c: int) -> None:
    """Any table, on batches below and above each path's bound (up to three slots:
    leave-one-out products against the re-laid table, the sweep, per-slot contractions;
    more: leave-one-out products for equal halves, the sweep and the split in halves):
    entry (b, s, x) is the sum of the table over every assignment with slot s in state x,
    weighted by the other slots' lam, enumerated here assignment by assignment."""
    rng = np.random.default_rng(size * 10 + c)
    table = torch.from_numpy(rng.random((c,) * size))
    if size <= TABLE_SLOTS:
        bounds = (SMALL_TABLE_ENTRIES // table.numel(), SWEPT_ENTRIES // table.numel())
    else:
        bounds = ((HALVES_ENTRIES if size % 2 == 0 else SMALL_BATCH_ENTRIES) // table.numel(),)
    states = torch.tensor(list(itertools.product(range(c), repeat=size)))  # every assignment [M, size]
    for rows in (1, 2, *(r for bound in bounds for r in (bound, bound + 1))):
        lam = torch.from_numpy(rng.random((rows, size, c)))
        lam[0, 1] = torch.nn.functional.one_hot(torch.tensor(c - 1), c)  # a clamped slot: zeros in its lam
        weights = lam[:, torch.arange(size), states]  # [rows, M, size]: each slot's lam at each assignment
        expected = torch.zeros(rows, size, c, dtype=lam.dtype)
        for s in range(size):
            others = table.flatten() * weights[:, :, [t for t in range(size) if t != s]].prod(dim=2)  # [rows, M]
            expected[:, s].index_add_(1, states[:, s], others)
        torch.testing.assert_close(table_slot_sums(table, lam), expected)
        if (prepared := prepared_table(table)) is not None:
            torch.testing.assert_close(table_slot_sums(table, lam, prepared), expected)


def test_tabulated_templates_give_the_slot_sums_of_their_spn() -> None:
    """Every template whose joint is small enough is tabulated: pairs and threes swept while
    the batch is small and contracted slot by slot above, a star (five slots) swept while
    small and contracted in two halves above, a pair of threes (two equal halves) read by
    leave-one-out products and contracted in two halves past ``HALVES_ENTRIES``; every
    path's slot sums equal dS/dlam of the SPN (autograd through its upward pass), as do the
    SPN passes of an untabulated factor."""
    spns = template_spns(["pair_of_threes", "star", "three", "pair", "singleton"])
    made = factors(spns)
    assert all(made[name].table is not None for name in ("pair_of_threes", "star", "three", "pair"))
    rng = np.random.default_rng(5)
    small = SMALL_BATCH_ENTRIES // made["star"].table.numel()
    swept = SWEPT_ENTRIES // made["three"].table.numel()
    six = HALVES_ENTRIES // made["pair_of_threes"].table.numel()
    cases = (
        ("three", 4), ("three", swept + 1), ("pair", 4), ("star", 4), ("star", small + 1),
        ("pair_of_threes", 1), ("pair_of_threes", 3), ("pair_of_threes", six), ("pair_of_threes", six + 1),
    )
    for name, rows in cases:
        lam = torch.from_numpy(rng.random((rows, spns[name].num_vars, C)))
        with torch.enable_grad():
            leaf = lam.clone().requires_grad_(True)
            (expected,) = torch.autograd.grad(spns[name].log_likelihood(leaf).exp().sum(), leaf)
        torch.testing.assert_close(made[name].slot_sums(lam), expected)
        torch.testing.assert_close(TemplateFactor.of(spns[name], tabulate=False).slot_sums(lam), expected)
    assert factors(spns, tabulate=False)["star"].table is None


def test_the_mpe_read_from_the_log_max_table_is_the_spns() -> None:
    """``max_{x, y} P(x, y) prod lam(x) = max_x max_y P(x, y) prod lam(x)``: on discrete,
    soft and mixed evidence the table's MPE value and assignment equal the SPN's
    max-product pass and decoding, for every tabulated template size."""
    spns = template_spns(["pair_of_threes", "star", "three", "pair", "singleton"])
    generator = torch.Generator().manual_seed(3)
    for name, spn in spns.items():
        if spn.num_vars == 1:
            continue
        factor = TemplateFactor.of(spn)
        codes = torch.randint(0, C + 1, (200, spn.num_vars), generator=generator)
        discrete = torch.cat([torch.eye(C), torch.ones(1, C)]).double()[codes]
        soft = torch.rand(200, spn.num_vars, C, generator=generator, dtype=torch.float64)
        mixed = torch.where(torch.rand(200, spn.num_vars, 1, generator=generator) < 0.5, discrete, soft)
        for lam in (discrete, soft, mixed):
            expected = spn.mpe(lam)
            log_value, assignment = table_mpe(factor.log_max_table, lam)
            assert torch.equal(assignment, expected.assignment), name
            torch.testing.assert_close(log_value, expected.log_value)


def test_a_template_whose_occurrences_all_dissolve_leaves_no_messages_behind() -> None:
    """A revision in which a template has no occurrence left (the pair (3, 4) became two
    singletons): the inherited totals lose that pair's messages, so they still add up to
    the unaries plus the kept factors' messages, and warm beliefs equal a cold start's."""
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    before = PartitionSet(5, 1, (occurrences("three", [(0, [0, 1, 2])]), occurrences("pair", [(0, [3, 4])]), occurrences("singleton", [])))
    after = PartitionSet(
        5, 1, (occurrences("three", [(0, [0, 1, 2])]), occurrences("pair", []), occurrences("singleton", [(0, [3]), (0, [4])]))
    )
    made = factors(template_spns(["three", "pair", "singleton"]))
    settings = BPSettings(tolerance=1e-10, iterations=100)
    lam = torch.from_numpy(np.random.default_rng(2).random((1, 5, C)) + 0.05)
    previous = MapBP(before, edges, made, settings)
    previous.beliefs(lam, warm=True)
    kept = (np.array([0]), np.zeros(0, dtype=np.int64), np.array([-1, -1]))
    bp = MapBP.successor(previous, after, edges, kept, np.arange(5))
    state = bp._state
    expected = torch.cat([bp.log_unary, torch.zeros(1, C, dtype=bp.log_unary.dtype)])[None].clone()
    for f, mu, exponent in zip(bp._factors, state.log_mu, state.exponent):
        expected.index_add_(1, f.index.flatten(), (exponent[..., None, None] * mu).flatten(1, 2))
    torch.testing.assert_close(state.total[:, :-1], expected[:, :-1])
    cold = MapBP(after, edges, made, settings).beliefs(lam)
    torch.testing.assert_close(bp.beliefs(lam, warm=True).marginals, cold.marginals, atol=1e-8, rtol=0)
