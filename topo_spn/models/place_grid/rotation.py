"""The k orientations of the rotation-invariant place-grid SPN (thesis 4.2.2).

The thesis puts a max node over k children, child j being the grid SPN on the grid rotated by
theta_j = 2 pi j / k, whose cells are tied to the inputs by the transform
(x', y') = (cos t x + sin t y, -sin t x + cos t y) followed by a floor. Here the transform
is applied to the places' continuous coordinates before the floor of the projection, and the
rotated copy is then projected with the same placement and collision rules as the upright
one (:func:`~topo_spn.models.place_grid.projection.project_map` with ``angle``). Applying it
to the integer cells of an already projected grid instead would quantise twice: at
non-right angles nearest-cell resampling duplicates some cells and drops others, so the
rotated map would never reproduce the upright grid. Done on the places, a map turned by
theta_j gives exactly the upright grid in orientation j (the placement commutes with
translation), so the max over the k copies is invariant under the k rotations.

The thesis' out-of-bound cells (cells of a rotated grid with no counterpart in the source
grid, fed 1) do not arise: every copy is a full projection of the places, so each cell is
either a place or empty (the observed unknown value). A place that falls outside the window
in some orientation is simply absent from that copy, as a place outside the upright window is.

The k copies of B maps are stacked into one evidence batch [B * k, cells, states] (row
``b * k + j``) so that the SPN is evaluated once for all of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import torch

from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.place_grid.projection import CellStates, GridSpec, PlaceGrid, project_map

Combine = Literal["max", "mixture"]
"""How the k orientations combine: the thesis' max node, or a uniform mixture (a sum node
with weights 1/k, a valid SPN whose value is a proper probability)."""


def orientation_angles(k: int) -> np.ndarray:
    """theta_j = 2 pi j / k, j = 0..k-1 (k = 1: the plain grid SPN)."""
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise ValueError(f"the number of orientations must be a positive int, got {k!r}")
    return 2.0 * np.pi * np.arange(k) / k


def project_orientations(
    topo_map: TopoMap,
    spec: GridSpec,
    states: CellStates,
    k: int,
    scores: np.ndarray | None = None,
    as_query: bool = False,
) -> list[PlaceGrid]:
    """The map projected in each of the k orientations (index 0 is the upright grid); see
    :func:`~topo_spn.models.place_grid.projection.project_map` for the arguments."""
    return [project_map(topo_map, spec, states, float(a), scores, as_query) for a in orientation_angles(k)]


def stack_evidence(grids: Sequence[Sequence[PlaceGrid]], dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Evidence [B * k, cells, states] of B maps' k orientations, row ``b * k + j``."""
    return torch.as_tensor(np.stack([g.evidence for copies in grids for g in copies]), dtype=dtype)


def combine_orientations(log_values: torch.Tensor, combine: Combine) -> tuple[torch.Tensor, torch.Tensor]:
    """Root value [B] and chosen orientation [B] from per-orientation log values [B, k].

    ``max``: the thesis' max node, whose chosen child is the argmax. ``mixture``:
    log (1/k) sum_j S_j; its "chosen" orientation is the one with the largest posterior,
    which is the same argmax.
    """
    best = log_values.argmax(dim=1)
    if combine == "max":
        return log_values.max(dim=1).values, best
    if combine == "mixture":
        return torch.logsumexp(log_values, dim=1) - np.log(log_values.shape[1]), best
    raise ValueError(f"combine must be 'max' or 'mixture', got {combine!r}")


def rotate_map(topo_map: TopoMap, angle: float) -> TopoMap:
    """A copy of the map turned by ``angle`` (rad, counter-clockwise) about its centroid:
    the test input of the rotation experiments (what a differently aligned SLAM map gives)."""
    rotated = topo_map.copy()
    if not len(topo_map):
        return rotated
    positions = topo_map.arrays().positions
    centre = positions.mean(axis=0)
    c, s = np.cos(angle), np.sin(angle)
    turned = (positions - centre) @ np.array([[c, s], [-s, c]]) + centre
    for (x, y), place in zip(turned, list(rotated.places.values())):
        rotated.update_place(Place(place.id, float(x), float(y), place.placeholder, place.category, place.evidence))
    return rotated
