"""The queries of the thesis' place-grid experiments (section 5): occlusions of grid cells
and hidden places of a map.

* Grid completion (thesis Fig. "map completion"): occluded cells are marginalised (all-ones
  indicators) whatever they hold, empty cells included, and MPE fills them in. Two kinds:
  a square *block* of cells centred on a random occupied cell (an occluded region) and
  *random* cells.
* Map completion: the categories of some places are hidden, the map's geometry (which cells
  hold places) stays known; the inferred cells are mapped back to the places.

Novelty swaps two classes' labels everywhere (:func:`topo_spn.graph.swap.swap_labels`, as
the evaluation does) and the scores are the evaluation's (:mod:`topo_spn.evaluation.metrics`).
"""

from __future__ import annotations

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.map_evidence import label_evidence
from topo_spn.models.place_grid.projection import GridSpec


def block_mask(values: np.ndarray, spec: GridSpec, size: int, empty: int, rng: np.random.Generator) -> np.ndarray:
    """[cells] a ``size`` x ``size`` block (clipped at the border) centred on a random cell
    that holds a place (any cell if none does)."""
    occupied = np.flatnonzero(values != empty)
    centre = int(rng.choice(occupied if occupied.size else np.arange(values.size)))
    row, col = divmod(centre, spec.cols)
    image = np.zeros((spec.rows, spec.cols), dtype=bool)
    half = size // 2
    image[max(row - half, 0) : row - half + size, max(col - half, 0) : col - half + size] = True
    return image.reshape(-1)


def random_cell_mask(num_cells: int, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """[cells] each cell occluded with probability ``fraction`` (at least one cell)."""
    mask = rng.random(num_cells) < fraction
    if not mask.any():
        mask[rng.integers(num_cells)] = True
    return mask


def occlude(evidence: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A copy of grid evidence [cells, states] with the ``mask`` cells marginalised."""
    out = evidence.copy()
    out[mask] = 1.0
    return out


def hidden_evidence(labels: np.ndarray, hidden: np.ndarray, num_classes: int) -> np.ndarray:
    """[N, C] evidence of a labelled map with the ``hidden`` places' categories unknown."""
    return label_evidence(np.where(hidden, -1, labels), num_classes)


def hide_categories(topo_map: TopoMap, hidden: np.ndarray) -> TopoMap:
    """A copy of the map whose ``hidden`` places ([N] bool, ``arrays()`` order) have no category."""
    query = topo_map.copy()
    for place, hide in zip(list(query.places.values()), hidden):
        if hide:
            query.set_category(place.id, None)
    return query
