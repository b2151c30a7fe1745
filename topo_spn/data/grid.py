"""Occupancy grids in the ROS convention (nav_msgs/OccupancyGrid, map_server files).

Kept as a plain dataclass so mapping and data code work without ROS: ``data[row, col]``
with row 0 at the origin's y (the bottom of the map image), values -1 unknown, 0 free,
100 occupied, as in nav_msgs/OccupancyGrid.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

UNKNOWN, FREE, OCCUPIED = -1, 0, 100
# nav_msgs values 1..99 are occupancy probabilities (percent); a cell at or above this one
# counts as occupied (the mapper's rule). Negative values are unknown.
OCCUPIED_THRESHOLD = 50


class GridError(ValueError):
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
