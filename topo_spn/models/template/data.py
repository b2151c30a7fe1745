"""Training rows of the template SPNs: category assignments of template occurrences.

Each labelled map is partitioned ``train_partitions`` times (thesis §4.3: "to capture
different combinations of nodes"); every occurrence gives one row per template slot order
it could equally have been matched in (its mirrored orders), so the SPN does not learn the
order the matcher happened to pick. Occurrences have different numbers of distinct orders
(a star with two arms has 2, with four arms 24); each is repeated cyclically to the
template's full symmetry count so that every occurrence weighs the same in training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.graph.partition import partition_graph
from topo_spn.graph.templates import PlaceGraph, Template
from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.map_evidence import labels
from topo_spn.spn.evidence import MISSING


def place_graph(topo_map: TopoMap) -> PlaceGraph:
    """The structure of a map, in the order of ``topo_map.arrays()``."""
    arrays = topo_map.arrays()
    return PlaceGraph.from_edges(arrays.num_places, arrays.edges)


@dataclass
class WeightedRows:
    """Distinct integer rows [U, size] (MISSING = marginalised) and their weights [U]."""

    rows: np.ndarray
    weights: np.ndarray

    @classmethod
    def merge(cls, parts: Sequence[WeightedRows], size: int) -> WeightedRows:
        """The union of ``parts`` with equal rows merged (weights summed)."""
        if not parts:
            return cls(np.zeros((0, size), dtype=np.int64), np.zeros(0))
        rows = np.concatenate([p.rows for p in parts])
        weights = np.concatenate([p.weights for p in parts])
        unique, inverse = np.unique(rows, axis=0, return_inverse=True)
        return cls(unique, np.bincount(inverse.ravel(), weights=weights, minlength=unique.shape[0]))


def mirrored_rows(template: Template, graph: PlaceGraph, places: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each occurrence's distinct best orders [M, size] and their weights [M] (1 / orders of
    their occurrence, so each occurrence sums to 1)."""
    variants = template.mirrored_orders(graph, places)  # [P, S, size]
    valid = variants[:, :, 0] >= 0
    weights = np.broadcast_to((1.0 / valid.sum(axis=1))[:, None], valid.shape)
    return variants[valid], weights[valid]


def occurrence_rows(
    topo_map: TopoMap,
    categories: tuple[str, ...],
    templates: Sequence[Template],
    partitions: int,
    rng: np.random.Generator,
) -> dict[str, WeightedRows]:
    """Per template name, the category assignments of its occurrences in ``partitions``
    partitions of ``topo_map`` (MISSING for empty slots and unlabelled places)."""
    truth = labels(topo_map, categories)
    graph = place_graph(topo_map)
    parts = partition_graph(graph, templates, partitions, rng)
    rows = {}
    for occ in parts.occurrences:
        places, weights = mirrored_rows(occ.template, graph, occ.places)
        states = np.where(places >= 0, truth[np.maximum(places, 0)], MISSING)
        rows[occ.template.name] = WeightedRows.merge([WeightedRows(states, weights)], occ.template.size)
    return rows
