"""Baselines: belief propagation is exact on trees; votes and priors behave as documented."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.baselines import Majority, NeighbourVote, PairwiseMRF

CATS = ("DW", "CR", "1PO")


def path_map(categories: list[str | None], extra_edges: tuple[tuple[int, int], ...] = ()) -> TopoMap:
    topo_map = TopoMap(CATS)
    for i, c in enumerate(categories):
        topo_map.add_place(Place(i, float(i), 0.0, category=c))
    for i in range(len(categories) - 1):
        topo_map.add_edge(i, i + 1)
    for a, b in extra_edges:
        topo_map.add_edge(a, b)
    return topo_map


@pytest.fixture(scope="module")
def training() -> list[TopoMap]:
    return [
        path_map(["CR", "CR", "DW", "1PO", "1PO", "DW", "CR"]),
        path_map(["CR", "DW", "1PO", "1PO", "1PO"]),
        path_map(["CR", "CR", "CR", "DW", "1PO"], ((0, 2),)),
    ]


def brute_force_marginals(mrf: PairwiseMRF, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
    n, c = lam.shape
    edges = topo_map.arrays().edges
    marginals = np.zeros((n, c))
    for x in itertools.product(range(c), repeat=n):
        x = np.array(x)
        weight = np.exp(mrf.log_unary[x].sum() + mrf.log_pairwise[x[edges[:, 0]], x[edges[:, 1]]].sum())
        weight *= np.prod(lam[np.arange(n), x])
        marginals[np.arange(n), x] += weight
    return marginals / marginals.sum(axis=1, keepdims=True)


def test_loopy_bp_is_exact_on_a_tree(training) -> None:
    mrf = PairwiseMRF.fit(training, CATS)
    assert np.allclose(mrf.log_pairwise, mrf.log_pairwise.T)
    tree = path_map(["CR", None, None, "1PO", None, None], ((1, 5),))
    lam = np.ones((6, 3))
    lam[0] = [0, 1, 0]
    lam[3] = [0, 0, 1]
    lam[4] = [0.2, 0.5, 0.3]  # soft evidence
    np.testing.assert_allclose(mrf.marginals(tree, lam[None])[0], brute_force_marginals(mrf, tree, lam), atol=1e-6)


def test_mrf_learns_that_doorways_sit_between_corridor_and_office(training) -> None:
    mrf = PairwiseMRF.fit(training, CATS)
    query = path_map(["CR", None, "1PO"])
    lam = np.ones((1, 3, 3))
    lam[0, 0] = [0, 1, 0]
    lam[0, 2] = [0, 0, 1]
    assert mrf.marginals(query, lam)[0, 1].argmax() == CATS.index("DW")
    assert mrf.novelty(query, np.array([[1, 0, 2], [0, 2, 1]]))[0] < mrf.novelty(query, np.array([[1, 0, 2], [0, 2, 1]]))[1]


def test_neighbour_vote_and_majority(training) -> None:
    vote = NeighbourVote.fit(training, CATS)
    query = path_map(["1PO", None, "1PO", None, None, None])  # 3..5: far from any observation
    lam = np.ones((1, 6, 3))
    lam[0, 0] = lam[0, 2] = [0, 0, 1]
    beliefs = vote.marginals(query, lam)[0]
    assert beliefs[1].argmax() == 2 and beliefs[3].argmax() == 2  # votes propagate along the path
    np.testing.assert_allclose(beliefs.sum(axis=1), 1.0)
    majority = Majority.fit(training, CATS)
    assert np.all(majority.marginals(query, np.ones((1, 6, 3))).argmax(axis=2) == CATS.index("CR"))  # 7 of 17
    labels = np.array([[1, 1, 1, 1, 1, 1], [1, 0, 2, 0, 2, 0]])
    assert vote.novelty(query, labels)[0] < vote.novelty(query, labels)[1]
    assert majority.novelty(query, labels)[0] < majority.novelty(query, labels)[1]


def test_maps_without_edges(training) -> None:
    lonely = TopoMap(CATS)
    lonely.add_place(Place(1, 0.0, 0.0))
    for cls in (Majority, NeighbourVote, PairwiseMRF):
        out = cls.fit(training, CATS).marginals(lonely, np.ones((2, 1, 3)))
        assert out.shape == (2, 1, 3) and np.allclose(out.sum(axis=2), 1.0)
