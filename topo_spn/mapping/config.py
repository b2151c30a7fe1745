"""Parameters of the topological mapper, in one validated dataclass.

Every length is in metres; the hard core, the reach of a place and the longest edge are
fractions of the place separation d_n, so that changing d_n alone scales the map. The
defaults are tuned on the COLD floors (0.02 m grids, office doors ~0.8 m wide) for the
thesis' d_n = 1.0 m; see
:mod:`topo_spn.mapping.potentials` for the formula each parameter enters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class MapperConfig:
    """Mapper parameters (see the module docstrings of ``potentials``, ``placeholders``,
    ``edges`` and ``mapper`` for where each is used)."""

    # φ_N: relation kernel between places (thesis eq. phi_n)
    place_separation: float = 1.0  # d_n
    sigma: float = 0.1  # σ of the kernel exp(-(d - d_n)^2 / 2σ^2)
    exclusion_fraction: float = 0.9  # hard core r_x = this x d_n: no placeholder closer to another place
    neighbour_floor: float = 1e-3  # ε: φ_N of a place with no neighbour in range
    absence_potential: float = 0.5  # τ: potential of E_i = 0 (a location without a place)
    # φ_I: existence potential from the occupancy grid
    d_min: float = 0.25  # no place closer than this to a non-free cell
    obstacle_decay: float = 10.0  # s (1/m): φ_obs = 1 - exp(-s (d - d_min))
    skeleton_weight: float = 0.5  # w_s: how much φ_I prefers the Voronoi skeleton
    skeleton_sigma: float = 0.2  # σ_s: width of the skeleton preference
    view_weight: float = 0.5  # w_v: how much φ_I prefers open positions
    d_view: float = 1.0  # clearance at which the view term saturates
    # analysis window
    window_size: float = 8.0  # side of the square window around the robot
    cell_size: float = 0.1  # analysis resolution (grid cells are pooled to this)
    free_fraction: float = 0.9  # a pooled block is free when this share of its cells is
    lattice_step: float = 0.2  # spacing of candidate placeholder positions
    sensor_range: float = 4.0  # candidates must be in line of sight within this range
    # placeholder selection (annealed Gibbs sampling, best sample kept)
    gibbs_sweeps: int = 100
    temperature_start: float = 0.5
    temperature_end: float = 0.05
    patience: int = 8  # stop after this many sweeps without a flip
    seed: int = 0
    # visited places and edges
    reach_fraction: float = 0.8  # the robot is "at" a place within this x d_n
    robot_radius: float = 0.15  # affordance paths keep this clearance (pooled grid: conservative by <= 1 cell)
    edge_max_fraction: float = 1.5  # edges (affordance, robot path) join places at most this x d_n apart
    detour_factor: float = 1.5  # path length <= factor x straight-line distance
    # pose stream (topo_spn.mapping.thinning): map a pose this far (straight line) from the last mapped one
    min_update_distance: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"MapperConfig.{f.name} must be finite, got {value}")
        positive = [
            "place_separation", "sigma", "neighbour_floor", "absence_potential",
            "obstacle_decay", "skeleton_sigma", "d_view", "window_size", "cell_size", "lattice_step",
            "sensor_range", "temperature_start", "temperature_end", "reach_fraction", "edge_max_fraction",
            "gibbs_sweeps", "patience",
        ]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"MapperConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("d_min", "robot_radius", "min_update_distance"):
            if getattr(self, name) < 0:
                raise ValueError(f"MapperConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not 0 < self.free_fraction <= 1:
            raise ValueError(f"MapperConfig.free_fraction must be in (0, 1], got {self.free_fraction}")
        for name in ("skeleton_weight", "view_weight"):
            if not 0 <= getattr(self, name) < 1:
                raise ValueError(f"MapperConfig.{name} must be in [0, 1), got {getattr(self, name)}")
        if not 0 < self.exclusion_fraction < 1:
            raise ValueError(f"MapperConfig.exclusion_fraction must be in (0, 1), got {self.exclusion_fraction}")
        if self.lattice_step < self.cell_size:
            raise ValueError("MapperConfig.lattice_step must be >= cell_size")
        if self.detour_factor < 1:
            raise ValueError(f"MapperConfig.detour_factor must be >= 1, got {self.detour_factor}")

    @property
    def exclusion_radius(self) -> float:
        """r_x (m): the hard core of the placeholder selection."""
        return self.exclusion_fraction * self.place_separation

    @property
    def reach_radius(self) -> float:
        """The robot is at a place it sees within this distance (m)."""
        return self.reach_fraction * self.place_separation

    @property
    def edge_max_length(self) -> float:
        """Longest edge (m)."""
        return self.edge_max_fraction * self.place_separation

    @property
    def interaction_range(self) -> float:
        """Distance beyond which the φ_N kernel is negligible (< 3.4e-4 of its peak)."""
        return self.place_separation + 4.0 * self.sigma

    @property
    def margin(self) -> float:
        """Extra border analysed around the window, so that clearance, skeleton and the edges
        of places near the window's rim see the grid beyond it."""
        return max(self.edge_max_length, self.d_view, self.interaction_range) + self.cell_size
