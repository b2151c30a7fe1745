r"""The potentials of P(E|G) (thesis §3.3, eq. p_eg; docs/design.md §5).

    P(E | G) = 1/Z  Π_i φ_I(E_i) φ_N(E_i, ℰ)

over binary existence variables E_i of candidate locations i; ℰ is the set of places
(existing ones and the E_i = 1).

Neighbour potential (thesis eq. phi_n), with a floor ε for a place that has no neighbour in
range (otherwise the first place in empty space would have potential 0) and a hard core
(no new placeholder closer than r_x to another place), without which the sum kernel would
reward packing places ever closer: every extra neighbour adds to the sum. (Visited places
are where the robot went; only the placeholders the mapper proposes obey the hard core.)::

    φ_N(E_i = 1, ℰ) = ε + Σ_{p ∈ ℰ, p ≠ i} exp(-(d(i,p) - d_n)² / 2σ²)     (0 if some d(i,p) < r_x)
    φ_N(E_i = 0, ℰ) · φ_I(E_i = 0) = τ

Existence potential from the grid, the family of DASH's public predecessor (free space at
least d_min from obstacles, closeness to the free space's Voronoi skeleton, a view term).
With d the clearance of location i (distance to the nearest non-free cell) and d_s its
distance to the skeleton::

    φ_I(E_i = 1) = φ_obs(d) · φ_skel(d_s) · φ_view(d)
    φ_obs(d)    = 1 - exp(-s (d - d_min))  for d > d_min, else 0  (no place where a robot cannot stand)
    φ_skel(d_s) = 1 - w_s + w_s exp(-d_s² / 2σ_s²)                (corridor centre lines, door centres)
    φ_view(d)   = 1 - w_v + w_v min(1, d / d_view)                (open positions see more)

Parameters (:class:`~topo_spn.mapping.config.MapperConfig`, defaults): d_n = 1.0,
σ = 0.1, r_x = 0.9, ε = 1e-3, τ = 0.5, d_min = 0.25, s = 10 /m, w_s = 0.5, σ_s = 0.2,
w_v = 0.5, d_view = 1.0. φ_I ∈ [0, 1]: on a 2 m corridor's centre line it is ≈ 0.97, 0.5 m
off it ≈ 0.33, and 0 within d_min of a wall.

The skeleton is the generalised Voronoi diagram of the non-free cells, read off the
Euclidean feature transform: a free cell lies on it when its nearest obstacle cell and a
neighbour's are far apart (more than max(2 cells, the smaller clearance of the two)) — then they are
closest to different obstacles. The clearance and skeleton come from the pooled window
(:mod:`topo_spn.mapping.local_grid`), so they are exact to one analysis cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from topo_spn.mapping.config import MapperConfig
from topo_spn.mapping.local_grid import LocalGrid


def neighbour_kernel(distance: np.ndarray | float, config: MapperConfig) -> np.ndarray:
    """exp(-(d - d_n)² / 2σ²): 1 at d = d_n, the term of one neighbour in φ_N."""
    d = np.asarray(distance, dtype=np.float64)
    return np.exp(-((d - config.place_separation) ** 2) / (2.0 * config.sigma**2))


def phi_n(location: np.ndarray, places: np.ndarray, config: MapperConfig) -> np.ndarray:
    """φ_N(E_i = 1, ℰ) of locations [N, 2] given the places [M, 2] (hard core included)."""
    location = np.asarray(location, dtype=np.float64).reshape(-1, 2)
    places = np.asarray(places, dtype=np.float64).reshape(-1, 2)
    d = np.linalg.norm(location[:, None, :] - places[None, :, :], axis=-1)
    value = config.neighbour_floor + neighbour_kernel(d, config).sum(axis=1)
    return np.where((d < config.exclusion_radius).any(axis=1), 0.0, value)


@dataclass(frozen=True)
class ExistenceField:
    """Per analysis cell: ``clearance`` d (m), ``skeleton`` mask, ``skeleton_distance`` d_s (m),
    ``log_phi`` = log φ_I(E = 1) (-inf where no place may be) and ``traversable`` (free with
    clearance >= robot_radius: where the robot's centre can go)."""

    clearance: np.ndarray
    skeleton: np.ndarray
    skeleton_distance: np.ndarray
    log_phi: np.ndarray
    traversable: np.ndarray


def existence_field(local: LocalGrid, config: MapperConfig) -> ExistenceField:
    """φ_I over the window's cells (see the module docstring for the formula)."""
    free = local.free
    cell = local.cell
    # Distance between cell centres to the nearest non-free cell; half a cell less reaches
    # that cell's boundary (a free cell next to a wall has clearance cell / 2).
    distance_cells, (near_row, near_col) = ndimage.distance_transform_edt(free, return_indices=True)
    clearance = np.where(free, (distance_cells - 0.5) * cell, 0.0)
    skeleton = _voronoi_skeleton(free, distance_cells, near_row, near_col)
    if skeleton.any():
        skeleton_distance = ndimage.distance_transform_edt(~skeleton) * cell
    else:  # no skeleton in the window (all free or all blocked): the term is neutral
        skeleton_distance = np.zeros_like(clearance)
    return ExistenceField(
        clearance=clearance,
        skeleton=skeleton,
        skeleton_distance=skeleton_distance,
        log_phi=log_existence(clearance, skeleton_distance, config),
        traversable=free & (clearance >= config.robot_radius),
    )


def log_existence(clearance: np.ndarray, skeleton_distance: np.ndarray, config: MapperConfig) -> np.ndarray:
    """log φ_I(E = 1) from clearance d and skeleton distance d_s (arrays of one shape)."""
    d = np.asarray(clearance, dtype=np.float64)
    d_s = np.asarray(skeleton_distance, dtype=np.float64)
    with np.errstate(divide="ignore"):
        obstacle = np.where(
            d > config.d_min, np.log1p(-np.exp(-config.obstacle_decay * np.maximum(d - config.d_min, 1e-12))), -np.inf
        )
    w_s, w_v = config.skeleton_weight, config.view_weight
    skel = np.log(1.0 - w_s + w_s * np.exp(-(d_s**2) / (2.0 * config.skeleton_sigma**2)))
    view = np.log(1.0 - w_v + w_v * np.minimum(1.0, np.maximum(d, 0.0) / config.d_view))
    return obstacle + skel + view


def _voronoi_skeleton(
    free: np.ndarray, distance_cells: np.ndarray, near_row: np.ndarray, near_col: np.ndarray
) -> np.ndarray:
    """Free cells whose nearest obstacle differs from a 4-/8-neighbour's (see module doc)."""
    skeleton = np.zeros_like(free)
    height, width = free.shape
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, height - dr), slice(max(0, -dc), width - max(0, dc)))
        b = (slice(dr, height), slice(max(0, dc), width - max(0, -dc)))
        sep2 = (near_row[a] - near_row[b]) ** 2 + (near_col[a] - near_col[b]) ** 2
        thresh = np.maximum(2.0, np.minimum(distance_cells[a], distance_cells[b]))
        ridge = (sep2 > thresh**2) & free[a] & free[b]
        skeleton[a] |= ridge
        skeleton[b] |= ridge
    return skeleton
