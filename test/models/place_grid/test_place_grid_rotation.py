"""Orientations of the rotation-invariant grid: a map turned by theta_j reproduces, in
orientation j, exactly the grid of the upright map; evidence stacking and root combination."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.place_grid.projection import CellStates, GridSpec, project_map
from topo_spn.models.place_grid.rotation import (
    combine_orientations,
    orientation_angles,
    project_orientations,
    rotate_map,
    stack_evidence,
)

CLASSES = ("DW", "CR", "1PO", "2PO")
STATES = CellStates(CLASSES)


def l_shaped_floor() -> TopoMap:
    """A corridor with a bend, doorways and offices: asymmetric, so orientations differ."""
    topo_map = TopoMap(CLASSES)
    rng = np.random.default_rng(0)
    places = [(0.0, y, "CR") for y in range(12)] + [(x, 11.0, "CR") for x in range(1, 7)]
    places += [(1.0, 3.0, "DW"), (2.0, 3.0, "1PO"), (2.0, 4.0, "1PO"), (-1.0, 7.0, "DW"), (-2.0, 7.0, "2PO")]
    places += [(-3.0, 7.0, "2PO"), (-2.0, 8.0, "2PO"), (4.0, 10.0, "DW"), (4.0, 9.0, None)]
    for i, (x, y, category) in enumerate(places):
        jitter = rng.uniform(-0.2, 0.2, 2)
        topo_map.add_place(Place(i, x + jitter[0] + 3.3, y + jitter[1] - 7.1, category=category))
    return topo_map


def test_orientation_angles() -> None:
    np.testing.assert_allclose(orientation_angles(8), np.arange(8) * np.pi / 4)
    assert orientation_angles(1).tolist() == [0.0]
    with pytest.raises(ValueError):
        orientation_angles(0)


def test_rotate_map_keeps_distances_and_the_centroid() -> None:
    topo_map = l_shaped_floor()
    turned = rotate_map(topo_map, 0.7)
    a, b = topo_map.arrays().positions, turned.arrays().positions
    np.testing.assert_allclose(a.mean(axis=0), b.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a - a[0], axis=1), np.linalg.norm(b - b[0], axis=1), atol=1e-12)
    assert [p.category for p in turned.places.values()] == [p.category for p in topo_map.places.values()]


@pytest.mark.parametrize("j", range(8))
def test_a_map_turned_by_theta_j_gives_the_upright_grid_in_orientation_j(j: int) -> None:
    spec = GridSpec(rows=15, cols=10, resolution=1.5)
    upright = project_map(l_shaped_floor(), spec, STATES)
    copies = project_orientations(rotate_map(l_shaped_floor(), orientation_angles(8)[j]), spec, STATES, 8)
    np.testing.assert_array_equal(copies[j].values, upright.values)
    np.testing.assert_array_equal(copies[j].place_cell, upright.place_cell)
    if j % 8:
        # ... while the same map projected without turning it back is a different grid.
        assert not np.array_equal(copies[0].values, upright.values)


def test_stack_evidence_is_map_major() -> None:
    spec = GridSpec(rows=3, cols=2)
    maps = [l_shaped_floor(), rotate_map(l_shaped_floor(), 1.0)]
    grids = [project_orientations(m, spec, STATES, 4) for m in maps]
    lam = stack_evidence(grids, dtype=torch.float64)
    assert lam.shape == (8, 6, 5) and lam.dtype == torch.float64
    np.testing.assert_array_equal(lam[1 * 4 + 2].numpy(), grids[1][2].evidence)


def test_combine_orientations_max_and_mixture() -> None:
    log_values = torch.tensor([[-3.0, -1.0, -2.0], [-5.0, -5.0, -4.0]])
    value, best = combine_orientations(log_values, "max")
    assert value.tolist() == [-1.0, -4.0] and best.tolist() == [1, 2]
    value, best = combine_orientations(log_values, "mixture")
    np.testing.assert_allclose(value, torch.logsumexp(log_values, 1) - np.log(3))
    assert best.tolist() == [1, 2]
    with pytest.raises(ValueError):
        combine_orientations(log_values, "mean")  # type: ignore[arg-type]
