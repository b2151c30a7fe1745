"""Algorithm 1 (vectorised): exact covers, K-best selection, coverage vs attempts."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.csgraph

from test_templates import grid_graph  # pytest puts this folder on sys.path (no __init__.py)
from topo_spn.graph import partition
from topo_spn.graph.partition import partition_graph, uncovered_vs_attempts
from topo_spn.graph.templates import PlaceGraph, TemplateError, ThreePath, template_list

TEMPLATE_SETS = [
    ["pair_of_threes", "three", "pair", "singleton"],
    ["pair_of_pairs", "pair_of_threes", "three", "pair", "singleton"],
    ["star", "three", "pair", "singleton"],
    ["pair", "singleton"],
    ["singleton"],
]


def random_graph(n: int, rng: np.random.Generator) -> PlaceGraph:
    """A sparse graph with several components and isolated places, like a partial map."""
    a = rng.integers(0, n, size=int(1.1 * n))
    b = a + rng.integers(1, 6, size=a.size)
    keep = b < n
    return PlaceGraph.from_edges(n, np.stack([a[keep], b[keep]], axis=1))


@pytest.mark.parametrize("names", TEMPLATE_SETS, ids=lambda n: n[0])
@pytest.mark.parametrize("seed", [0, 1])
def test_every_partition_covers_every_place_exactly_once(names, seed) -> None:
    rng = np.random.default_rng(seed)
    templates = template_list(names)
    for graph in (grid_graph(7, 9), random_graph(120, rng), PlaceGraph.from_edges(5, np.zeros((0, 2)))):
        parts = partition_graph(graph, templates, 6, rng, attempts=9)
        assert parts.num_partitions == 6
        parts.check_exact_cover()
        for occ in parts.occurrences:
            assert occ.places.shape[1] == occ.template.size
            assert np.all((occ.partition >= 0) & (occ.partition < 6))
            filled = occ.places >= 0
            assert filled[:, 0].all()  # slot 0 is always a place
            for row in occ.places[: 50]:
                assert is_connected(graph, row[row >= 0]), (occ.template.name, row)


def is_connected(graph: PlaceGraph, places: np.ndarray) -> bool:
    """Whether ``places`` induce a connected subgraph of ``graph``."""
    inside = np.isin(graph.edges, places).all(axis=1)
    local = np.searchsorted(np.sort(places), graph.edges[inside])
    adjacency = scipy.sparse.coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])), shape=(places.size,) * 2)
    return scipy.sparse.csgraph.connected_components(adjacency, directed=False)[0] == 1


def test_large_templates_cover_most_places_of_a_grid() -> None:
    graph = grid_graph(10, 15)
    parts = partition_graph(graph, template_list(TEMPLATE_SETS[0]), 20, np.random.default_rng(0))
    share = parts.covered_by("pair_of_threes").mean()
    assert share > 0.6, share


def test_keeping_the_best_attempts_lowers_the_occurrence_count() -> None:
    graph = random_graph(300, np.random.default_rng(3))
    templates = template_list(TEMPLATE_SETS[0])
    plain = partition_graph(graph, templates, 10, np.random.default_rng(4)).occurrences_per_partition()
    best = partition_graph(graph, templates, 10, np.random.default_rng(4), attempts=40).occurrences_per_partition()
    assert best.mean() < plain.mean()


def test_free_degrees_counted_in_one_pass_partition_as_column_by_column(monkeypatch: pytest.MonkeyPatch) -> None:
    """Small batches count free neighbours in one pass, large ones a column at a time: the
    same counts, so the same partitions from the same seed."""
    graph = random_graph(120, np.random.default_rng(5))
    templates = template_list(TEMPLATE_SETS[0])
    one_pass = partition_graph(graph, templates, 6, np.random.default_rng(8), attempts=12)
    monkeypatch.setattr(partition, "FEW_NEIGHBOURS", 0)
    by_column = partition_graph(graph, templates, 6, np.random.default_rng(8), attempts=12)
    for x, y in zip(one_pass.occurrences, by_column.occurrences):
        assert np.array_equal(x.places, y.places) and np.array_equal(x.partition, y.partition)


def test_partition_is_reproducible_from_the_seed() -> None:
    graph = grid_graph(5, 5)
    templates = template_list(TEMPLATE_SETS[0])
    a = partition_graph(graph, templates, 4, np.random.default_rng(7))
    b = partition_graph(graph, templates, 4, np.random.default_rng(7))
    for x, y in zip(a.occurrences, b.occurrences):
        assert np.array_equal(x.places, y.places) and np.array_equal(x.partition, y.partition)


def test_invalid_arguments() -> None:
    graph = grid_graph(2, 2)
    templates = template_list(["pair", "singleton"])
    with pytest.raises(TemplateError):
        partition_graph(graph, templates, 0, np.random.default_rng(0))
    with pytest.raises(TemplateError):
        partition_graph(graph, templates, 5, np.random.default_rng(0), attempts=3)
    with pytest.raises(TemplateError):
        partition_graph(graph, templates[:1], 2, np.random.default_rng(0))


def test_uncovered_places_drop_with_the_number_of_attempts() -> None:
    graph = random_graph(200, np.random.default_rng(5))
    curve = uncovered_vs_attempts(graph, ThreePath(), 12, np.random.default_rng(6))
    assert curve.shape == (12,)
    adjacency = scipy.sparse.coo_matrix((np.ones(len(graph.edges)), graph.edges.T), shape=(200, 200))
    _, component = scipy.sparse.csgraph.connected_components(adjacency, directed=False)
    never = int(np.sum(np.bincount(component)[component] < 3))  # no path fits in a component of 1-2 places
    assert np.all(np.diff(curve) <= 0) and curve[-1] >= never
    assert curve[-1] - never < (curve[0] - never) / 2
