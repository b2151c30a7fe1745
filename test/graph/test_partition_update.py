"""Incremental partitions across map revisions: exact covers of valid occurrences after
random sequences of additions, removals and edge changes; what is kept; determinism."""

from __future__ import annotations

import numpy as np
import pytest

from test_partition import is_connected, random_graph  # pytest puts this folder on sys.path
from topo_spn.graph.partition import partition_graph
from topo_spn.graph.partition_update import index_map, structure_change, update_partitions
from topo_spn.graph.templates import PlaceGraph, TemplateError, template_list

NAMES = ["isolated", "pair_of_threes", "three", "pair", "singleton"]


def has_edges(graph: PlaceGraph, pairs: list[tuple[int, int]]) -> bool:
    a, b = np.array(pairs).T
    return bool(graph.has_edge(a, b).all())


def assert_valid(graph: PlaceGraph, parts) -> None:
    """Exact cover; every occurrence connected and shaped as its template says."""
    parts.check_exact_cover()
    for occ in parts.occurrences:
        for row in occ.places:
            filled = row[row >= 0]
            assert is_connected(graph, filled), (occ.template.name, row)
            if occ.template.name == "three":
                assert has_edges(graph, [(row[0], row[1]), (row[1], row[2])])
            elif occ.template.name == "pair":
                assert has_edges(graph, [(row[0], row[1])])
            elif occ.template.name == "pair_of_threes":
                assert has_edges(graph, [(row[0], row[1]), (row[1], row[2]), (row[3], row[4]), (row[4], row[5])])
            elif occ.template.name == "isolated":
                assert (graph.neighbors[row[0]] < 0).all()


class Revisions:
    """A map as place ids and id-pair edges, edited at random the way a mapper edits it."""

    def __init__(self, rng: np.random.Generator, n: int = 60) -> None:
        self.rng = rng
        graph = random_graph(n, rng)
        self.ids = rng.permutation(np.arange(1000, 1000 + n))
        self.edges = {(int(self.ids[a]), int(self.ids[b])) for a, b in graph.edges}
        self.next_id = 5000

    def edit(self) -> None:
        op = self.rng.integers(5)
        ids = list(self.ids)
        if op == 0 or len(ids) < 8:  # a new place joined to one or two others
            new = self.next_id
            self.next_id += 1
            for other in self.rng.choice(ids, size=min(len(ids), int(self.rng.integers(1, 3))), replace=False):
                self.edges.add((new, int(other)))
            ids.append(new)
        elif op == 1:  # a place removed with its edges
            gone = int(self.rng.choice(ids))
            ids.remove(gone)
            self.edges = {e for e in self.edges if gone not in e}
        elif op == 2:  # a new edge
            a, b = self.rng.choice(ids, size=2, replace=False)
            self.edges.add((int(a), int(b)))
        elif op == 3 and self.edges:  # an edge removed
            self.edges.discard(sorted(self.edges)[int(self.rng.integers(len(self.edges)))])
        else:  # same structure, places listed in another order
            pass
        self.ids = self.rng.permutation(np.array(ids, dtype=np.int64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, PlaceGraph]:
        position = {int(i): k for k, i in enumerate(self.ids)}
        edges = np.array([(position[a], position[b]) for a, b in sorted(self.edges)], dtype=np.int64).reshape(-1, 2)
        return self.ids.copy(), edges, PlaceGraph.from_edges(self.ids.size, edges)


@pytest.mark.parametrize("seed", range(12))
def test_random_edits_keep_exact_covers_of_valid_occurrences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    templates = template_list(NAMES)
    revisions = Revisions(rng)
    ids, edges, graph = revisions.arrays()
    parts = partition_graph(graph, templates, 6, rng)
    for _ in range(15):
        revisions.edit()
        new_ids, new_edges, new_graph = revisions.arrays()
        new_of_old = index_map(ids, new_ids)
        changed = structure_change(ids, edges, new_ids, new_edges).changed
        update = update_partitions(parts, new_of_old, changed, new_graph, templates, rng)
        assert_valid(new_graph, update.partitions)
        for old, new, kept in zip(parts.occurrences, update.partitions.occurrences, update.kept):
            same = kept >= 0  # kept occurrences: the same places (renumbered), same partition
            np.testing.assert_array_equal(new.partition[same], old.partition[kept[same]])
            mapped = np.where(old.places[kept[same]] >= 0, new_of_old[np.maximum(old.places[kept[same]], 0)], -1)
            np.testing.assert_array_equal(new.places[same], mapped)
            assert not changed[new.places[same][new.places[same] >= 0]].any()
        ids, edges, graph, parts = new_ids, new_edges, new_graph, update.partitions


def test_changed_places_are_new_places_and_the_ends_of_edges_added_or_lost() -> None:
    ids = np.array([10, 11, 12, 13])
    edges = np.array([[0, 1], [1, 2], [2, 3]])  # 10-11-12-13
    new_ids = np.array([14, 13, 12, 11])  # 10 removed, 14 added, order changed
    new_edges = np.array([[3, 2], [2, 1], [0, 1]])  # 11-12, 12-13 (kept), 14-13 (new)
    np.testing.assert_array_equal(index_map(ids, new_ids), [-1, 3, 2, 1])
    np.testing.assert_array_equal(structure_change(ids, edges, new_ids, new_edges).changed, [True, True, False, True])
    same = structure_change(ids, edges, ids[::-1], 3 - edges)  # renumbered only
    assert not same.changed.any() and same.lost == 0 and same.added.shape == (0, 2) and not same.only_grew
    change = structure_change(ids, edges, new_ids, new_edges)
    assert change.lost == 1 and change.added.tolist() == [[0, 1]] and not change.only_grew  # 10-11 lost with 10


def test_a_map_that_only_grew_says_so_and_names_its_new_edges() -> None:
    ids, edges = np.array([10, 11, 12]), np.array([[0, 1], [1, 2]])
    grown = structure_change(ids, edges, np.array([10, 11, 12, 20]), np.array([[1, 0], [2, 1], [3, 2], [0, 2]]))
    assert grown.only_grew and grown.lost == 0
    assert grown.added.tolist() == [[0, 2], [2, 3]] and grown.changed.tolist() == [True, False, True, True]
    rewired = structure_change(ids, edges, np.array([10, 11, 12, 20]), np.array([[0, 1], [2, 3]]))  # 11-12 gone
    assert rewired.lost == 1 and not rewired.only_grew


def test_an_unchanged_map_keeps_every_occurrence() -> None:
    rng = np.random.default_rng(3)
    graph = random_graph(80, rng)
    templates = template_list(NAMES)
    parts = partition_graph(graph, templates, 5, rng)
    update = update_partitions(parts, np.arange(80), np.zeros(80, dtype=bool), graph, templates, rng)
    assert update.repartitioned == 0
    assert all((kept >= 0).all() for kept in update.kept)
    for old, new in zip(parts.occurrences, update.partitions.occurrences):
        np.testing.assert_array_equal(old.places, new.places)


def test_updates_are_deterministic_for_a_given_sequence() -> None:
    def run() -> list[np.ndarray]:
        rng = np.random.default_rng(11)
        revisions = Revisions(np.random.default_rng(5))
        ids, edges, graph = revisions.arrays()
        parts = partition_graph(graph, template_list(NAMES), 4, rng)
        for _ in range(6):
            revisions.edit()
            new_ids, new_edges, graph = revisions.arrays()
            update = update_partitions(
                parts, index_map(ids, new_ids), structure_change(ids, edges, new_ids, new_edges).changed, graph, template_list(NAMES), rng
            )
            ids, edges, parts = new_ids, new_edges, update.partitions
        return [occ.places for occ in parts.occurrences]

    for a, b in zip(run(), run()):
        np.testing.assert_array_equal(a, b)


def test_other_templates_than_the_previous_partitions_are_refused() -> None:
    graph = random_graph(20, np.random.default_rng(0))
    parts = partition_graph(graph, template_list(NAMES), 2, np.random.default_rng(0))
    with pytest.raises(TemplateError, match="templates"):
        update_partitions(parts, np.arange(20), np.zeros(20, dtype=bool), graph, template_list(["pair", "singleton"]), np.random.default_rng(0))
