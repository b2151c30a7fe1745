"""Map-BP factor weights: from scratch they are the edge-normalised exponents and unary sums
their definitions give (checked by enumeration over occurrences and edges); updated from the
previous revision through random edits they equal a fresh computation."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "graph"))
from test_partition_update import NAMES, Revisions  # noqa: E402  (the graph tests' revision generator)
from topo_spn.graph.partition import PartitionSet, partition_graph  # noqa: E402
from topo_spn.graph.partition_update import index_map, structure_change, update_partitions  # noqa: E402
from topo_spn.graph.templates import template_list  # noqa: E402
from topo_spn.models.template.factor_weights import FactorWeights, factor_weights, updated_factor_weights  # noqa: E402

C = 3


def slot_marginals(partitions: PartitionSet) -> list[torch.Tensor]:
    rng = np.random.default_rng(len(partitions.occurrences))
    return [torch.from_numpy(np.log(rng.dirichlet(np.ones(C), occ.template.size))).float() for occ in partitions.occurrences]


def enumerated(partitions: PartitionSet, edges: np.ndarray, log_qs: list[torch.Tensor], strength: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Exponents and unary sums by their definitions, one occurrence and one edge at a time."""
    pairs = {tuple(sorted(map(int, e))) for e in edges if e[0] != e[1]}
    inside = []
    for occ in partitions.occurrences:
        for row in occ.places:
            members = set(row[row >= 0].tolist())
            inside.append([e for e in pairs if e[0] in members and e[1] in members])
    coverage = {e: sum(e in edges_of for edges_of in inside) for e in pairs}
    means = [strength * np.mean([1 / coverage[e] for e in edges_of]) if edges_of else 0.0 for edges_of in inside]
    sizes = np.cumsum([len(occ) for occ in partitions.occurrences])[:-1]
    unary = np.zeros((partitions.num_places, C))
    for occ, log_q in zip(partitions.occurrences, log_qs):
        for row in occ.places:
            for slot, place in enumerate(row):
                if place >= 0:
                    unary[place] += log_q[slot].double().numpy() / partitions.num_partitions
    return list(np.split(np.array(means), sizes)), unary


def assert_same(weights: FactorWeights, alphas: list[np.ndarray], unary: np.ndarray) -> None:
    for mine, theirs in zip(weights.alphas, alphas):
        np.testing.assert_allclose(mine, theirs, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(weights.log_unary_sum.numpy(), unary, atol=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_fresh_weights_are_the_definitions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ids, edges, graph = Revisions(rng, n=40).arrays()
    parts = partition_graph(graph, template_list(NAMES), 5, rng)
    log_qs = slot_marginals(parts)
    assert_same(factor_weights(parts, edges, log_qs, 1.5), *enumerated(parts, edges, log_qs, 1.5))


@pytest.mark.parametrize("seed", range(8))
def test_weights_updated_through_random_edits_equal_fresh_ones(seed: int) -> None:
    rng = np.random.default_rng(seed)
    templates = template_list(NAMES)
    revisions = Revisions(rng)
    ids, edges, graph = revisions.arrays()
    parts = partition_graph(graph, templates, 6, rng)
    log_qs = slot_marginals(parts)
    weights = factor_weights(parts, edges, log_qs, 1.0)
    for _ in range(15):
        revisions.edit()
        new_ids, new_edges, new_graph = revisions.arrays()
        new_of_old = index_map(ids, new_ids)
        update = update_partitions(parts, new_of_old, structure_change(ids, edges, new_ids, new_edges).changed, new_graph, templates, rng)
        step = updated_factor_weights(weights, parts, update.partitions, new_edges, update.kept, new_of_old, log_qs, 1.0)
        fresh = factor_weights(update.partitions, new_edges, log_qs, 1.0)
        assert_same(step.weights, list(fresh.alphas), fresh.log_unary_sum.numpy())
        np.testing.assert_array_equal(step.weights.coverage, fresh.coverage)
        for recomputed, kept, new_alpha, old_alpha in zip(step.recomputed, update.kept, fresh.alphas, weights.alphas):
            same = (kept >= 0) & ~recomputed  # what was not recomputed kept its exponent
            np.testing.assert_allclose(new_alpha[same], old_alpha[kept[same]], rtol=1e-12)
        ids, edges, parts, weights = new_ids, new_edges, update.partitions, step.weights
