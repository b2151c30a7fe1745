"""Templates' vectorised match_graph: every match is a connected structure of free places."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.graph.templates import (
    PAD,
    Pair,
    PlaceGraph,
    Singleton,
    Star,
    TemplateError,
    ThreePath,
    pair_of_threes,
    template_by_name,
    template_list,
)


def grid_graph(rows: int, cols: int) -> PlaceGraph:
    idx = np.arange(rows * cols).reshape(rows, cols)
    edges = np.concatenate(
        [np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)]
    )
    return PlaceGraph.from_edges(rows * cols, edges)


def test_place_graph_neighbours_and_edges() -> None:
    graph = PlaceGraph.from_edges(4, np.array([[0, 1], [1, 0], [2, 1], [3, 2]]))
    assert graph.edges.tolist() == [[0, 1], [1, 2], [2, 3]]
    assert sorted(graph.neighbors[1][graph.neighbors[1] >= 0].tolist()) == [0, 2]
    assert graph.has_edge(np.array([0, 1, 0, PAD]), np.array([1, 0, 2, 0])).tolist() == [True, True, False, False]
    empty = PlaceGraph.from_edges(3, np.zeros((0, 2)))
    assert empty.neighbors.shape == (3, 0) and empty.edges.shape == (0, 2)
    with pytest.raises(TemplateError):
        PlaceGraph.from_edges(2, np.array([[0, 2]]))
    with pytest.raises(TemplateError):
        PlaceGraph.from_edges(2, np.array([[1, 1]]))


@pytest.mark.parametrize("template", [Singleton(), Pair(), ThreePath(), Star()], ids=lambda t: t.name)
def test_matches_are_connected_free_and_contain_the_pivot(template) -> None:
    graph = grid_graph(6, 7)
    rng = np.random.default_rng(1)
    available = rng.random((3, graph.num_places)) < 0.7
    part, pivot = np.nonzero(available)
    places, ok = template.match_graph(graph, part, pivot, available, rng)
    assert places.shape == (part.size, template.size) and ok.any()
    for k, v, row in zip(part[ok], pivot[ok], places[ok]):
        filled = row[row >= 0]
        assert v in filled and len(set(filled)) == filled.size
        assert available[k, filled].all()
        if template.name == "three":
            assert graph.has_edge(row[[0]], row[[1]])[0] and graph.has_edge(row[[1]], row[[2]])[0]
        elif template.size > 1:  # pair and star: every other slot is a neighbour of slot 0
            assert graph.has_edge(np.full(filled.size - 1, row[0]), filled[1:]).all()
        if template.name == "star":
            assert filled.size - 1 >= template.min_arms and np.all(row[1 : filled.size] >= 0)


def test_three_path_uses_the_pivot_as_an_end_when_it_has_one_free_neighbour() -> None:
    graph = PlaceGraph.from_edges(3, np.array([[0, 1], [1, 2]]))
    places, ok = ThreePath().match_graph(graph, np.array([0]), np.array([0]), np.ones((1, 3), bool), np.random.default_rng(0))
    assert ok[0] and places[0].tolist() == [0, 1, 2]


def test_mirrored_orders() -> None:
    graph = grid_graph(1, 6)  # a path 0-1-2-3-4-5
    assert Pair().mirrored_orders(graph, np.array([[0, 1]]))[0].tolist() == [[0, 1], [1, 0]]
    three = ThreePath().mirrored_orders(graph, np.array([[0, 1, 2]]))[0]
    assert three.tolist() == [[0, 1, 2], [2, 1, 0]]
    # a pair of paths linked end to end: only the order with the link in the middle and its reverse
    pot = pair_of_threes().mirrored_orders(graph, np.array([[0, 1, 2, 3, 4, 5]]))[0]
    kept = sorted(tuple(r) for r in pot if r[0] != PAD)
    assert kept == [(0, 1, 2, 3, 4, 5), (5, 4, 3, 2, 1, 0)]
    # nested: two such pairs linked end to end read the same way (of 128 symmetric orders)
    long_path = grid_graph(1, 12)
    pairs = template_by_name("pair_of_pairs")
    assert pairs.size == 12 and pairs.symmetries.shape == (128, 12)
    kept = sorted(tuple(r) for r in pairs.mirrored_orders(long_path, np.arange(12)[None])[0] if r[0] != PAD)
    assert kept == [tuple(range(12)), tuple(range(11, -1, -1))]
    # a star with two arms: the arms swap, empty slots stay last
    star = Star().mirrored_orders(graph, np.array([[1, 0, 2, PAD, PAD]]))[0]
    kept = sorted(tuple(r) for r in star if r[0] != PAD)
    assert kept == [(1, 0, 2, PAD, PAD), (1, 2, 0, PAD, PAD)]


def test_template_list_validation() -> None:
    assert [t.name for t in template_list(["pair_of_threes", "three", "pair", "singleton"])] == [
        "pair_of_threes",
        "three",
        "pair",
        "singleton",
    ]
    with pytest.raises(TemplateError, match="end with 'singleton'"):
        template_list(["three", "pair"])
    with pytest.raises(TemplateError, match="duplicate"):
        template_list(["pair", "pair", "singleton"])
    with pytest.raises(TemplateError, match="unknown template"):
        template_by_name("hexagon")
    with pytest.raises(TemplateError):
        Star(max_arms=2, min_arms=3)
