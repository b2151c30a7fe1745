"""Occupancy grids in the ROS convention (nav_msgs/OccupancyGrid, map_server files).

Kept as a plain dataclass so mapping and data code work without ROS: ``data[row, col]``
with row 0 at the origin's y (the bottom of the map image), values -1 unknown, 0 free,
100 occupied, as in nav_msgs/OccupancyGrid.

nav_msgs also allows 1..99 (occupancy probabilities, percent). One rule reads them
everywhere: a value at or above :data:`OCCUPIED_THRESHOLD` is occupied, a smaller
non-negative one free, a negative one unknown. :func:`grid_from_row_major` is the one
converter of a message's row-major data: it keeps the raw values (bags round-trip exactly,
and the place classifier applies the rule itself when it casts rays) or folds them into
the three states by that rule (the mapper, whose analysis knows only the three).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from topo_spn.data.errors import DataError

UNKNOWN, FREE, OCCUPIED = -1, 0, 100
OCCUPIED_THRESHOLD = 50  # occupancy percent from which a cell is occupied (module docstring)


class GridError(DataError, ValueError):
    """An occupancy grid or map file is malformed."""


@dataclass
class OccupancyGrid:
    """A 2-D occupancy grid: ``data`` int8 [height, width], cell (r, c) covers
    x in origin_x + [c, c+1) * resolution, y in origin_y + [r, r+1) * resolution."""

    data: np.ndarray
    resolution: float
    origin_x: float = 0.0
    origin_y: float = 0.0

    def __post_init__(self) -> None:
        self.data = np.asarray(self.data, dtype=np.int8)
        if self.data.ndim != 2 or self.data.size == 0:
            raise GridError(f"occupancy grid must be a non-empty 2-D array, got shape {self.data.shape}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise GridError(f"grid resolution must be positive, got {self.resolution}")
        if not (np.isfinite(self.origin_x) and np.isfinite(self.origin_y)):
            raise GridError("grid origin must be finite")

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    def world_to_cell(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) integer indices of the cells containing the points (may be out of bounds)."""
        col = np.floor((np.asarray(x) - self.origin_x) / self.resolution).astype(np.int64)
        row = np.floor((np.asarray(y) - self.origin_y) / self.resolution).astype(np.int64)
        return row, col

    def cell_to_world(self, row: np.ndarray | int, col: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """Centre (x, y) of cells."""
        x = self.origin_x + (np.asarray(col) + 0.5) * self.resolution
        y = self.origin_y + (np.asarray(row) + 0.5) * self.resolution
        return x, y

    def in_bounds(self, row: np.ndarray | int, col: np.ndarray | int) -> np.ndarray:
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)


def grid_from_row_major(
    data: Sequence[int] | np.ndarray,
    width: int,
    height: int,
    resolution: float,
    origin_x: float = 0.0,
    origin_y: float = 0.0,
    *,
    thresholded: bool,
) -> OccupancyGrid:
    """The grid of row-major ``data`` as nav_msgs/OccupancyGrid carries it (row 0 at the origin).

    ``thresholded`` (a required choice, since callers need different things): False keeps
    every value as it is; True requires -1..100 and folds the values into
    UNKNOWN/FREE/OCCUPIED by :data:`OCCUPIED_THRESHOLD`. Raises :class:`GridError` for a
    grid without cells, a length that is not ``width * height``, or (thresholded) values
    outside -1..100. At most 3 bytes of temporaries per cell (int8 in, int8 out): grids can be huge."""
    if width <= 0 or height <= 0:
        raise GridError(f"grid has no cells ({width} x {height})")
    array = np.asarray(data) if thresholded else np.asarray(data, dtype=np.int8)
    if array.size != width * height:
        raise GridError(f"grid data has {array.size} values for {width} x {height} = {width * height} cells")
    values = array.reshape(height, width)
    cells = _three_states(values) if thresholded else values.copy()  # a copy: the message keeps its buffer
    return OccupancyGrid(cells, float(resolution), float(origin_x), float(origin_y))


def _three_states(values: np.ndarray) -> np.ndarray:
    """UNKNOWN/FREE/OCCUPIED (int8) of nav_msgs values -1..100 by :data:`OCCUPIED_THRESHOLD`."""
    if values.min() < UNKNOWN or values.max() > OCCUPIED:
        raise GridError("grid values must be -1 (unknown) or 0..100")
    cells = np.full(values.shape, FREE, dtype=np.int8)
    cells[values < 0] = UNKNOWN
    cells[values >= OCCUPIED_THRESHOLD] = OCCUPIED
    return cells


def load_map_server_yaml(yaml_path: Path) -> OccupancyGrid:
    """Read a map_server map (YAML + image) into an :class:`OccupancyGrid`.

    Follows map_server's "trinary" mode: p = (255 - grey) / 255 (or grey / 255 when
    ``negate``); p > occupied_thresh -> occupied, p < free_thresh -> free, else unknown.
    If the image the YAML names is missing but a same-stem ``.png`` exists beside it, that
    is used (COLD's YAML names map.pgm while the file is map.png).
    """
    from PIL import Image  # imported here: only map-file users need Pillow

    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise GridError(f"{yaml_path}: cannot read map YAML: {exc}") from exc
    if not isinstance(meta, dict):
        raise GridError(f"{yaml_path}: map YAML is not a mapping")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise GridError(f"{yaml_path}: map YAML lacks '{key}'")
    image_path = yaml_path.parent / str(meta["image"])
    if not image_path.exists() and image_path.with_suffix(".png").exists():
        image_path = image_path.with_suffix(".png")
    try:
        grey = np.asarray(Image.open(image_path).convert("L"), dtype=np.float64)
    except OSError as exc:
        raise GridError(f"{yaml_path}: cannot read map image {image_path}: {exc}") from exc
    p = grey / 255.0 if int(meta.get("negate", 0)) else (255.0 - grey) / 255.0
    data = np.full(grey.shape, UNKNOWN, dtype=np.int8)
    data[p > float(meta.get("occupied_thresh", 0.65))] = OCCUPIED
    data[p < float(meta.get("free_thresh", 0.196))] = FREE
    origin = meta["origin"]
    # Image row 0 is the top of the map; grid row 0 is the bottom.
    return OccupancyGrid(np.flipud(data).copy(), float(meta["resolution"]), float(origin[0]), float(origin[1]))
