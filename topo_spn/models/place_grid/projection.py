"""Projection of a topological map onto a fixed-size place grid, and back (thesis 4.2.1).

The place-grid method models every map through one m x n grid of cells, so that a single SPN
over the cells can model maps of any size and shape. This module owns the geometry: which
cell each place falls in, which place represents a cell when several collide, what value an
empty cell takes, and the inverse map from cells back to the map's places (so that inference
on the grid fills in the topological map).

Conventions (documented choices):

* Axes: rows follow y and columns follow x, row 0 at the smallest y (as in an occupancy
  grid), so the thesis' 15 x 10 grid at 1.5 m covers 22.5 m along y and 15 m along x, which
  fits the Stockholm floors (about 12 m by 17-26 m).
* Cell states: each cell variable has ``C + 1`` states, the C classes and, last, the
  thesis' *unknown* value (``CellStates.empty``), which an empty cell takes as an observed
  value (the thesis' choice, followed here, rather than marginalising empty cells). It also
  stands for the categories the class set leaves out (the thesis folds kitchens, meeting
  rooms, ... into unknown), so a place of the set's unknown class gets it too. An *occluded*
  cell is a different thing: its indicators are all ones, i.e. it is marginalised (or decoded
  by MPE). A place whose category is unobserved is in between: the cell is not empty, so its
  indicators are ones for the classes and, only when the map's category set keeps the
  unknown class, for the unknown value too.
* Placement: the thesis' equation, cell = floor((p - p_min) / r), i.e. the grid's corner at
  the smallest x and y over the map's places. A map larger than the grid is cropped: the
  window is moved by whole cells (so cell boundaries stay those of the thesis' equation) to
  the position covering the most places, the smallest shift winning ties, so a map that fits
  keeps the thesis' origin exactly. The placement depends only on the places' relative
  positions, so it commutes with translation; the rotation-invariant model relies on that.
* Collisions: the place with the highest phi_I score (when scores are given) represents the
  cell, else the one nearest the cell centre; remaining ties go to the earlier place.
* Evidence per cell: the representing place's row. Ground truth (training, scoring) observes
  every labelled place; a query follows the observation rule shared by all models
  (:mod:`topo_spn.models.map_evidence`): a clamped category is one-hot, soft evidence gives
  likelihoods (a map's unknown class, if it has one, feeding the unknown value), anything
  else, placeholders included, is unobserved (see the cell states above). The other places
  of a collided cell receive the cell's inference but give no evidence.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.errors import ModelError
from topo_spn.models.map_evidence import label_evidence, labels, map_evidence

LATENT = -1
"""Value of a cell whose state is not observed (a place of unknown category, or occluded)."""

OUTSIDE = -1
"""Cell index of a place outside the grid window, and place index of an empty cell."""


class PlaceGridError(ModelError, ValueError):
    """A grid specification or a map does not fit the place-grid model."""


@dataclass(frozen=True)
class GridSpec:
    """Grid shape and resolution (m per cell); the thesis uses 15 x 10 at 1.5 m."""

    rows: int = 15
    cols: int = 10
    resolution: float = 1.5

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise PlaceGridError(f"GridSpec.{name} must be a positive int, got {value!r}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise PlaceGridError(f"GridSpec.resolution must be positive, got {self.resolution!r}")

    @property
    def num_cells(self) -> int:
        return self.rows * self.cols


@dataclass(frozen=True)
class CellStates:
    """The states of a cell variable: the classes in order, then the unknown value."""

    classes: tuple[str, ...]
    unknown: str = "UN"

    def __post_init__(self) -> None:
        object.__setattr__(self, "classes", tuple(self.classes))
        if not self.classes or len(set(self.classes)) != len(self.classes) or self.unknown in self.classes:
            raise PlaceGridError(f"cell states need distinct classes without {self.unknown!r}, got {self.classes}")

    @property
    def empty(self) -> int:
        """State index of the unknown value (empty cells, places of the unknown class)."""
        return len(self.classes)

    @property
    def num_states(self) -> int:
        return len(self.classes) + 1

    @property
    def names(self) -> tuple[str, ...]:
        return self.classes + (self.unknown,)

    def lookup(self, categories: tuple[str, ...]) -> np.ndarray:
        """State index of each of a map's categories (a class, or the unknown class)."""
        names = {name: i for i, name in enumerate(self.names)}
        if missing := [c for c in categories if c not in names]:
            raise PlaceGridError(f"map categories {missing} are neither classes {self.classes} nor {self.unknown!r}")
        return np.array([names[c] for c in categories], dtype=np.int64)


@dataclass(frozen=True)
class PlaceGrid:
    """A map projected onto the grid; flat cell index = row * cols + col.

    Attributes:
        spec: the grid.
        origin: (x, y) of the outer corner of cell (0, 0), in the frame the map was projected
            in (the map frame rotated by ``angle``).
        angle: rotation (rad) the map was turned by, clockwise, before projecting (0: as given).
        values: [cells] state per cell: a class index, ``states.empty``, or :data:`LATENT`.
        evidence: [cells, states] indicator values for the SPN.
        cell_place: [cells] index (``topo_map.arrays()`` order) of the place representing
            each cell, :data:`OUTSIDE` for an empty cell.
        place_cell: [N] cell of each place, :data:`OUTSIDE` when the window does not cover it.
    """

    spec: GridSpec
    origin: tuple[float, float]
    angle: float
    values: np.ndarray
    evidence: np.ndarray
    cell_place: np.ndarray
    place_cell: np.ndarray

    def image(self) -> np.ndarray:
        """``values`` as a [rows, cols] array (row 0 at the smallest y)."""
        return self.values.reshape(self.spec.rows, self.spec.cols)

    def to_places(self, cell_values: np.ndarray, fill: float | int = OUTSIDE) -> np.ndarray:
        """The inverse mapping: per-cell results [cells, ...] -> per-place [N, ...]. Each
        place takes its cell's value (collided places share it); places outside the window
        take ``fill``."""
        cell_values = np.asarray(cell_values)
        if cell_values.shape[:1] != (self.spec.num_cells,):
            raise PlaceGridError(f"expected {self.spec.num_cells} cells first, got shape {cell_values.shape}")
        inside = (self.place_cell >= 0).reshape((-1,) + (1,) * (cell_values.ndim - 1))
        taken = cell_values[np.maximum(self.place_cell, 0)]
        return np.where(inside, taken, np.asarray(fill).astype(cell_values.dtype))

    def with_place_evidence(self, rows: np.ndarray) -> PlaceGrid:
        """This grid's geometry with per-place indicator rows [N, states]: each cell takes its
        representing place's row, an empty cell the observed unknown value; ``values`` is the
        state of a one-hot row and :data:`LATENT` otherwise."""
        rows = np.asarray(rows, dtype=np.float64)
        if rows.shape[:1] != self.place_cell.shape or rows.ndim != 2:
            raise PlaceGridError(f"expected [{self.place_cell.size}, states] place rows, got shape {rows.shape}")
        occupied = self.cell_place >= 0
        evidence = np.zeros((self.spec.num_cells, rows.shape[1]))
        evidence[~occupied, rows.shape[1] - 1] = 1.0
        evidence[occupied] = rows[self.cell_place[occupied]]
        one_hot = (np.count_nonzero(evidence, axis=1) == 1)
        values = np.where(one_hot, evidence.argmax(axis=1), LATENT)
        return dataclasses.replace(self, values=values, evidence=evidence)


def grid_origin(positions: np.ndarray, spec: GridSpec) -> np.ndarray:
    """Corner of the grid window for places at ``positions`` [N, 2] (x, y): the thesis'
    (x_min, y_min), moved by whole cells to the crop covering the most places (ties: the
    smallest shift) when the map is larger than the grid."""
    if len(positions) == 0:
        return np.zeros(2)
    low = positions.min(axis=0)
    cells = np.floor((positions - low) / spec.resolution).astype(np.int64)  # [N, 2] (col, row)
    counts = np.zeros((cells[:, 1].max() + 1, cells[:, 0].max() + 1), dtype=np.int64)
    np.add.at(counts, (cells[:, 1], cells[:, 0]), 1)
    # Places covered by the window at every (row, col) shift, from the integral image.
    integral = np.pad(counts.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    rows, cols = min(spec.rows, counts.shape[0]), min(spec.cols, counts.shape[1])
    covered = integral[rows:, cols:] - integral[:-rows, cols:] - integral[rows:, :-cols] + integral[:-rows, :-cols]
    row, col = np.unravel_index(int(np.argmax(covered)), covered.shape)  # first maximum: smallest shift
    return low + np.array([col, row], dtype=np.float64) * spec.resolution


def rotate_positions(positions: np.ndarray, angle: float) -> np.ndarray:
    """Positions [N, 2] turned by -``angle`` about the map frame's origin: the thesis'
    transform (x', y') = (cos t x + sin t y, -sin t x + cos t y), on continuous coordinates."""
    c, s = np.cos(angle), np.sin(angle)
    return positions @ np.array([[c, -s], [s, c]])


def project_map(
    topo_map: TopoMap,
    spec: GridSpec,
    states: CellStates,
    angle: float = 0.0,
    scores: np.ndarray | None = None,
    as_query: bool = False,
) -> PlaceGrid:
    """Project ``topo_map`` onto the grid (see the module docstring for the rules).

    ``angle`` turns the map by -angle first (one orientation of the rotation-invariant SPN);
    ``scores`` are optional per-place phi_I values ([N], ``arrays()`` order) for collisions.
    ``as_query`` selects what a place reveals: False, its label (every labelled place,
    placeholders too: ground truth and training data); True, the observation rule shared by
    all models (:mod:`topo_spn.models.map_evidence`: placeholders and unlabelled places are
    inferred, soft evidence is used as likelihoods).
    """
    arrays = topo_map.arrays()
    n = arrays.num_places
    if scores is not None and np.shape(scores) != (n,):
        raise PlaceGridError(f"expected {n} phi_I scores, got shape {np.shape(scores)}")
    positions = rotate_positions(arrays.positions, angle) if angle else arrays.positions
    origin = grid_origin(positions, spec)
    col_row = np.floor((positions - origin) / spec.resolution).astype(np.int64).reshape(n, 2)
    inside = (col_row[:, 0] >= 0) & (col_row[:, 0] < spec.cols) & (col_row[:, 1] >= 0) & (col_row[:, 1] < spec.rows)
    place_cell = np.where(inside, col_row[:, 1] * spec.cols + col_row[:, 0], OUTSIDE)

    cell_place = _collision_winners(place_cell, positions, origin, spec, scores)
    geometry = PlaceGrid(
        spec,
        (float(origin[0]), float(origin[1])),
        float(angle),
        values=np.empty(0, dtype=np.int64),
        evidence=np.empty((0, states.num_states)),
        cell_place=cell_place,
        place_cell=place_cell,
    )
    return geometry.with_place_evidence(place_rows(topo_map, states, as_query))


def _collision_winners(
    place_cell: np.ndarray, positions: np.ndarray, origin: np.ndarray, spec: GridSpec, scores: np.ndarray | None
) -> np.ndarray:
    """[cells] the place representing each cell: highest score, then nearest the centre."""
    cell_place = np.full(spec.num_cells, OUTSIDE, dtype=np.int64)
    members = np.flatnonzero(place_cell >= 0)
    if members.size == 0:
        return cell_place
    cells = place_cell[members]
    centres = origin + (np.stack([cells % spec.cols, cells // spec.cols], axis=1) + 0.5) * spec.resolution
    distance = np.linalg.norm(positions[members] - centres, axis=1)
    score = np.zeros(members.size) if scores is None else -np.asarray(scores, dtype=np.float64)[members]
    order = np.lexsort((members, distance, score, cells))  # last key is the primary one
    first = np.ones(order.size, dtype=bool)
    first[1:] = cells[order][1:] != cells[order][:-1]
    cell_place[cells[order][first]] = members[order][first]
    return cell_place


def place_rows(topo_map: TopoMap, states: CellStates, as_query: bool = False) -> np.ndarray:
    """Indicator rows [N, states] of every place, before the projection (see :func:`project_map`)."""
    categories = topo_map.categories
    if as_query:
        lam = map_evidence(topo_map, categories)
    else:
        lam = label_evidence(labels(topo_map, categories), len(categories))
    return category_rows(lam, states, states.lookup(categories))


def category_rows(lam: np.ndarray, states: CellStates, lookup: np.ndarray) -> np.ndarray:
    """Per-category indicator rows [..., C] -> per-state rows [..., states]: category k feeds
    state ``lookup[k]``, each row scaled to a maximum of 1 (only ratios matter). A place is
    never an empty cell, so the unknown value gets weight only from a category that maps to
    it (a map's unknown class): an unobserved place of a map without that class is one of
    the classes, one of a map with it may also be of another category."""
    lam = np.asarray(lam, dtype=np.float64)
    rows = np.zeros(lam.shape[:-1] + (states.num_states,))
    np.add.at(np.moveaxis(rows, -1, 0), lookup, np.moveaxis(lam, -1, 0))
    peak = rows.max(axis=-1, keepdims=True)
    if np.any(peak <= 0):
        raise PlaceGridError("the evidence of a place gives no weight to any state")
    return rows / peak
