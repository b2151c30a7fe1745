"""Place graphs with hubs (issue #15): memory linear in edges, valid partitions, and normal
maps partitioned bit for bit as before the neighbour table was capped."""

from __future__ import annotations

import hashlib
import tracemalloc

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.csgraph

from test_partition import is_connected  # pytest puts this folder on sys.path (no __init__.py)
from topo_spn.graph.partition import PartitionSet, partition_graph
from topo_spn.graph.partition_update import index_map, structure_change, update_partitions
from topo_spn.graph.templates import PAD, TABLE_DEGREE, PlaceGraph, pick_available_neighbors, template_list

DEFAULT = ["isolated", "pair_of_threes", "three", "pair", "singleton"]
ALL = ["isolated", "pair_of_pairs", "star", "three", "pair", "singleton"]
SETS = {"default": DEFAULT, "all": ALL}


# ---------------------------------------------------------------------- graphs
def star_edges(n: int) -> np.ndarray:
    """Place 0 joined to every other place."""
    return np.stack([np.zeros(n - 1, dtype=np.int64), np.arange(1, n)], axis=1)


def sparse_edges(n: int, rng: np.random.Generator) -> np.ndarray:
    """About 1.1 n short-range edges: components, isolated places, degrees up to ~6."""
    a = rng.integers(0, n, size=int(1.1 * n))
    b = a + rng.integers(1, 6, size=a.size)
    keep = b < n
    return np.stack([a[keep], b[keep]], axis=1)


def hub_edges(n: int, rng: np.random.Generator) -> np.ndarray:
    """A sparse map with a few hubs of very different degrees, joined to each other too."""
    edges = [sparse_edges(n, rng)]
    hubs = rng.choice(n, size=6, replace=False)
    for hub, degree in zip(hubs, (n - 1, n // 2, 300, 60, 20, 17)):
        others = rng.choice(np.setdiff1d(np.arange(n), [hub]), size=min(degree, n - 1), replace=False)
        edges.append(np.stack([np.full(others.size, hub), others], axis=1))
    edges.append(np.array([(a, b) for a in hubs for b in hubs if a < b]))
    return np.concatenate(edges)


def heavy_tailed_edges(n: int, rng: np.random.Generator) -> np.ndarray:
    """An eighth of the places of degree ~40, the rest sparse: a mean degree of ~12 (so a
    table of 26 columns), and hubs by the hundred."""
    heavy = rng.choice(n, size=n // 8, replace=False)
    ends = rng.integers(0, n, size=(heavy.size, 40))
    edges = np.stack([np.repeat(heavy, 40), ends.ravel()], axis=1)
    edges = np.concatenate([edges, sparse_edges(n, rng)])
    return edges[edges[:, 0] != edges[:, 1]]


def edge_keys(n: int, edges: np.ndarray) -> np.ndarray:
    edges = np.asarray(edges).reshape(-1, 2)
    return np.unique(np.minimum(edges[:, 0], edges[:, 1]) * n + np.maximum(edges[:, 0], edges[:, 1]))


# ---------------------------------------------------------------------- what a valid partition is
def adjacent(keys: np.ndarray, n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise: is a-b an edge (by the input edges, not by the graph under test)?"""
    return (a >= 0) & (b >= 0) & np.isin(np.minimum(a, b) * n + np.maximum(a, b), keys)


def linked(keys: np.ndarray, n: int, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """[P] some place of ``left`` [P, a] neighbours some place of ``right`` [P, b]."""
    return np.any(
        [adjacent(keys, n, left[:, i], right[:, j]) for i in range(left.shape[1]) for j in range(right.shape[1])], axis=0
    )


def is_pair_of_threes(keys: np.ndarray, n: int, p: np.ndarray) -> np.ndarray:
    e = lambda i, j: adjacent(keys, n, p[:, i], p[:, j])  # noqa: E731
    return e(0, 1) & e(1, 2) & e(3, 4) & e(4, 5) & linked(keys, n, p[:, :3], p[:, 3:])


def assert_valid(n: int, edges: np.ndarray, graph: PlaceGraph, parts: PartitionSet) -> None:
    """Exact cover; each occurrence has its template's shape in real edges (so is connected)."""
    parts.check_exact_cover()
    keys = edge_keys(n, edges)
    degree = np.bincount((keys // n), minlength=n) + np.bincount(keys % n, minlength=n)
    for occ in parts.occurrences:
        p, name = occ.places, occ.template.name
        assert (p[:, 0] >= 0).all(), name
        e = lambda i, j: adjacent(keys, n, p[:, i], p[:, j])  # noqa: E731
        if name == "isolated":
            ok = degree[p[:, 0]] == 0
        elif name == "singleton":
            ok = np.ones(len(occ), dtype=bool)
        elif name == "pair":
            ok = e(0, 1)
        elif name == "three":
            ok = e(0, 1) & e(1, 2)
        elif name == "star":
            arms = p[:, 1:] >= 0
            centre = np.broadcast_to(p[:, :1], p[:, 1:].shape)
            ok = (arms.sum(axis=1) >= 2) & np.all(adjacent(keys, n, centre, p[:, 1:]) | ~arms, axis=1)
        elif name == "pair_of_threes":
            ok = is_pair_of_threes(keys, n, p)
        elif name == "pair_of_pairs":
            halves = is_pair_of_threes(keys, n, p[:, :6]) & is_pair_of_threes(keys, n, p[:, 6:])
            ok = halves & linked(keys, n, p[:, :6], p[:, 6:])
        else:
            raise AssertionError(f"unexpected template {name}")
        assert ok.all(), (name, p[~ok][:3])
        filled = (p >= 0).sum(axis=1)
        for row in p[filled > 1][:40]:  # and, independently, connected
            assert is_connected(graph, row[row >= 0]), (name, row)


# ---------------------------------------------------------------------- memory
def test_a_star_of_thousands_of_places_has_a_linear_table_and_partitions_in_little_memory() -> None:
    n = 3_000
    edges = star_edges(n)
    graph = PlaceGraph.from_edges(n, edges)
    old_table = n * (n - 1) * 8  # [N, max degree] int64, as the table was
    assert graph.neighbors.shape == (n, TABLE_DEGREE)
    assert graph.hubs is not None and graph.hubs.places.tolist() == [0]
    assert graph.nbytes <= 8 * (TABLE_DEGREE * n + 3 * (n - 1) + 2) + 64  # table + lists + edge keys
    assert graph.nbytes * 100 < old_table
    tracemalloc.start()
    try:
        parts = partition_graph(graph, template_list(ALL), 8, np.random.default_rng(0))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20  # the old table's gathers: K x N x N x ~13 bytes, ~0.9 GB here
    assert_valid(n, edges, graph, parts)


def test_the_table_is_capped_only_where_a_place_outgrows_it() -> None:
    rng = np.random.default_rng(0)
    bounded = PlaceGraph.from_edges(17, star_edges(17))  # degree 16 = TABLE_DEGREE: complete table
    assert bounded.hubs is None and bounded.neighbors.shape == (17, 16)
    over = PlaceGraph.from_edges(18, star_edges(18))
    assert over.hubs is not None and over.neighbors.shape == (18, 16)
    np.testing.assert_array_equal(over.neighbors[0], np.arange(1, 17))  # a hub's lowest neighbours
    np.testing.assert_array_equal(over.hubs.neighbors, np.arange(1, 18))
    complete = np.array([(a, b) for a in range(30) for b in range(a + 1, 30)])  # every degree 29
    dense = PlaceGraph.from_edges(30, complete)
    assert dense.hubs is None and dense.neighbors.shape == (30, 29)  # width up to 2 x mean degree
    n = 2_000
    heavy = PlaceGraph.from_edges(n, heavy_tailed_edges(n, rng))
    assert heavy.hubs is not None and heavy.hubs.places.size > n // 10
    assert heavy.neighbors.shape[1] <= 2 * -(-2 * heavy.edges.shape[0] // n)
    assert heavy.nbytes <= 8 * (2 * heavy.edges.shape[0] + n) * 4


@pytest.mark.parametrize("make", [star_edges, hub_edges, heavy_tailed_edges, sparse_edges], ids=lambda f: f.__name__)
def test_edges_has_edge_and_components_are_exact_with_hubs(make) -> None:
    rng = np.random.default_rng(4)
    n = 700
    edges = make(n) if make is star_edges else make(n, rng)
    graph = PlaceGraph.from_edges(n, np.concatenate([edges, edges[:5, ::-1]]))  # repeats count once
    keys = edge_keys(n, edges)
    np.testing.assert_array_equal(graph.edges, np.stack([keys // n, keys % n], axis=1))
    a, b = rng.integers(-1, n, size=(2, 20_000))
    a, b = np.concatenate([a, keys // n, keys % n]), np.concatenate([b, keys % n, keys // n])
    expected = (a >= 0) & (b >= 0) & np.isin(np.minimum(a, b) * n + np.maximum(a, b), keys)
    np.testing.assert_array_equal(graph.has_edge(a, b), expected)
    adjacency = scipy.sparse.coo_matrix((np.ones(keys.size), (keys // n, keys % n)), shape=(n, n))
    count, labels = scipy.sparse.csgraph.connected_components(adjacency, directed=False)
    np.testing.assert_array_equal(graph.components(), labels)
    rows = np.nonzero(graph.neighbors >= 0)
    assert adjacent(keys, n, rows[0], graph.neighbors[rows]).all()  # the table lists only real edges
    degree = np.bincount(keys // n, minlength=n) + np.bincount(keys % n, minlength=n)
    complete = graph.hub_index(np.arange(n)) < 0
    np.testing.assert_array_equal((graph.neighbors[complete] >= 0).sum(axis=1), degree[complete])


# ---------------------------------------------------------------------- valid partitions
@pytest.mark.parametrize("names", list(SETS.values()) + [["star", "three", "pair", "singleton"]], ids=lambda n: n[1])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_partitions_of_hub_graphs_are_exact_covers_of_real_occurrences(names, seed) -> None:
    rng = np.random.default_rng(seed)
    for n, edges in ((1_500, star_edges(1_500)), (800, hub_edges(800, rng)), (600, heavy_tailed_edges(600, rng))):
        graph = PlaceGraph.from_edges(n, edges)
        assert graph.hubs is not None
        parts = partition_graph(graph, template_list(names), 6, rng, attempts=9)
        assert_valid(n, edges, graph, parts)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_revisions_of_hub_graphs_stay_exact_covers_of_real_occurrences(seed) -> None:
    rng = np.random.default_rng(seed)
    n = 800
    edges = hub_edges(n, rng)
    graph = PlaceGraph.from_edges(n, edges)
    templates = template_list(ALL)
    parts = partition_graph(graph, templates, 5, rng)
    ids = np.arange(n)
    for _ in range(4):  # new edges at the hubs and elsewhere
        hub = graph.hubs.places[rng.integers(graph.hubs.places.size)]
        extra = np.concatenate([np.stack([np.full(5, hub), rng.integers(0, n, 5)], axis=1), rng.integers(0, n, (5, 2))])
        new_edges = np.concatenate([edges, extra[extra[:, 0] != extra[:, 1]]])
        new_graph = PlaceGraph.from_edges(n, new_edges)
        changed = structure_change(ids, graph.edges, ids, new_graph.edges).changed
        parts = update_partitions(parts, index_map(ids, ids), changed, new_graph, templates, rng).partitions
        assert_valid(n, new_edges, new_graph, parts)
        edges, graph = new_edges, new_graph


def test_a_hub_draws_from_all_its_available_neighbours() -> None:
    n, k, count = 300, 3, 4
    rng = np.random.default_rng(7)
    graph = PlaceGraph.from_edges(n, np.concatenate([star_edges(n), [[1, 2], [2, 3]]]))
    available = rng.random((k, n)) < 0.5
    available[:, 0] = True
    rows = 3_000
    part = rng.integers(0, k, rows)
    centre = np.zeros(rows, dtype=np.int64)
    centre[:100] = 2  # a few rows at an ordinary place
    exclude = rng.integers(1, n, rows)
    chosen, found = pick_available_neighbors(graph, part, centre, available, rng, count, exclude)
    for r in range(rows):
        picks = chosen[r][chosen[r] >= 0]
        neighbours = np.arange(1, n) if centre[r] == 0 else [0, 1, 3]
        free = {int(v) for v in neighbours if available[part[r], v] and v != exclude[r]}
        assert found[r] == picks.size == min(count, len(free))
        assert set(picks.tolist()) <= free and len(set(picks.tolist())) == picks.size
        assert (chosen[r][picks.size:] == PAD).all()
    for p in range(k):  # beyond the hub's table row: every available leaf is drawn
        hub_rows = (part == p) & (centre == 0)
        assert set(chosen[hub_rows].ravel().tolist()) - {PAD} == set(np.nonzero(available[p, 1:])[0] + 1)


# ---------------------------------------------------------------------- normal maps: unchanged
def grid_edges(rows: int, cols: int) -> np.ndarray:
    idx = np.arange(rows * cols).reshape(rows, cols)
    return np.concatenate(
        [np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)]
    )


def degree_16_edges(n: int, rng: np.random.Generator) -> np.ndarray:
    """A sparse map with three places of degree up to 16 = TABLE_DEGREE (the cap's boundary)."""
    edges = [sparse_edges(n, rng)]
    for hub in (3, 50, 77):
        others = rng.choice(np.setdiff1d(np.arange(n), [hub]), size=16, replace=False)
        edges.append(np.stack([np.full(16, hub), others], axis=1))
    graph = PlaceGraph.from_edges(n, np.concatenate(edges))
    degree = np.bincount(graph.edges.ravel(), minlength=n)
    return graph.edges[(degree[graph.edges[:, 0]] <= 16) & (degree[graph.edges[:, 1]] <= 16)]


def normal_graphs() -> dict[str, tuple[int, np.ndarray]]:
    rng = np.random.default_rng(5)
    return {
        "grid": (63, grid_edges(7, 9)),
        "sparse": (300, sparse_edges(300, rng)),
        "degree16": (120, degree_16_edges(120, rng)),
    }


def digest(parts: PartitionSet) -> str:
    h = hashlib.blake2b(digest_size=12)
    for occ in parts.occurrences:
        h.update(occ.template.name.encode())
        h.update(occ.partition.astype(np.int64).tobytes())
        h.update(occ.places.astype(np.int64).tobytes())
    return h.hexdigest()


# Recorded from the implementation before the table was capped (uncapped [N, max degree]):
# (partitions, their update after six new edges) for each graph, template set and seed.
EXPECTED = {
    ("grid", "default", 0): ("10167b732f3e5e788facc730", "d990550ffc39b0303f8bac87"),
    ("grid", "default", 1): ("540bd925f1ebf024a12dbcaa", "fe374bab7077350fbb5ff616"),
    ("grid", "all", 0): ("67d426f8e4fb50943b1f6186", "9628b3b94961dcdd292f7357"),
    ("grid", "all", 1): ("3766407790d05be0412854a5", "3b352408e4bb86d7625e0853"),
    ("sparse", "default", 0): ("6ed3050c3d4e1cefdf0636b7", "d5a619f01613207e8feaf976"),
    ("sparse", "default", 1): ("c52f01bee42cc9d0a0d91e98", "5f9e9ff685d7eab46ac6ba6c"),
    ("sparse", "all", 0): ("2946c5b93152f9e40e7d7b84", "300eb238d09c68b9280c43ab"),
    ("sparse", "all", 1): ("67c9ae1ac78a1166e348345a", "b503a5588319329641fef31b"),
    ("degree16", "default", 0): ("603bb92134fab5e049eaa1ff", "ad4788846fdaca000bab48f1"),
    ("degree16", "default", 1): ("1cd86977ec7b3c19800fd0c7", "2c9f676792e73c340f244d2f"),
    ("degree16", "all", 0): ("0e78784e85fb2c8a2f546216", "395e1ba39261d47957af3baf"),
    ("degree16", "all", 1): ("bfd034965abbc8296dcbeb11", "7f69050a3460bfd25377ff76"),
}
TABLES = {  # digest and width of each graph's neighbour table, as before
    "grid": ("1aa3bd5c7957eeec110614db", 4),
    "sparse": ("36670b848185d8cc5bcd25cf", 5),
    "degree16": ("74f04e93d65869879d640a78", 16),
}


@pytest.mark.parametrize("key", sorted(EXPECTED), ids=lambda k: "-".join(map(str, k)))
def test_normal_maps_partition_bit_for_bit_as_before(key) -> None:
    name, set_name, seed = key
    n, edges = normal_graphs()[name]
    graph = PlaceGraph.from_edges(n, edges)
    assert graph.hubs is None
    table_digest, width = TABLES[name]
    assert graph.neighbors.shape == (n, width)
    assert hashlib.blake2b(graph.neighbors.tobytes(), digest_size=12).hexdigest() == table_digest
    templates = template_list(SETS[set_name])
    parts = partition_graph(graph, templates, 5, np.random.default_rng(seed), attempts=8)
    rng = np.random.default_rng(seed + 10)
    extra = rng.integers(0, n, size=(6, 2))
    new_graph = PlaceGraph.from_edges(n, np.concatenate([edges, extra[extra[:, 0] != extra[:, 1]]]))
    assert new_graph.hubs is None
    ids = np.arange(n)
    changed = structure_change(ids, graph.edges, ids, new_graph.edges).changed
    update = update_partitions(parts, index_map(ids, ids), changed, new_graph, templates, np.random.default_rng(seed + 20))
    assert (digest(parts), digest(update.partitions)) == EXPECTED[key]
