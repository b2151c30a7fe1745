"""A mapper's state saved to, and resumed from, a rosbag2 bag (``topo_mapper``'s
``~/save_map`` and ``~/load_map``), without ROS.

A snapshot *is* a sequence bag (:mod:`topo_spn.data.bags`): the occupancy grid on ``/map``,
the poses the mapper mapped on ``/amcl_pose`` and the topological map on ``/topo_map``. So
it is written atomically and CRC-sealed, checked before it is read, and ``topo-spn
replay`` and ``topo-spn train`` take it as any recorded sequence. What the mapper keeps
beside the map (feasible pairs, which edges the robot drove) is rebuilt from the map on
loading (:meth:`~topo_spn.mapping.mapper.TopologicalMapper.restore`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from topo_spn.data.bags import BagError, read_sequence_bag, write_sequence_bag
from topo_spn.data.grid import OccupancyGrid
from topo_spn.data.sequence import Sequence
from topo_spn.graph.topo_map import TopoMap
from topo_spn.mapping.errors import MappingError
from topo_spn.mapping.mapper import InputLimits, MapperInputError, TopologicalMapper


class SnapshotError(MappingError, ValueError):
    """A snapshot cannot be written, or read into this mapper; the message says why."""


def save_snapshot(path: Path | str, topo_map: TopoMap, grid: OccupancyGrid | None, poses: np.ndarray) -> Path:
    """Write the map, its grid and the mapped poses ([T, 4] rows of t, x, y, yaw, in time
    order) as a new bag at ``path``; an existing ``path`` is refused, never replaced."""
    path = Path(path)
    if path.exists():
        raise SnapshotError(f"{path}: exists already; a saved map is never replaced, choose a new path")
    if grid is None:
        raise SnapshotError(f"{path}: nothing to save: no occupancy grid received yet")
    try:
        return write_sequence_bag(Sequence(path.name, grid, poses, topo_map), path)
    except BagError as exc:
        raise SnapshotError(str(exc)) from exc


def load_snapshot(mapper: TopologicalMapper, path: Path | str, limits: InputLimits) -> Sequence:
    """Read the bag at ``path`` and resume ``mapper`` from it; returns what was read.

    The mapper is unchanged when the bag is missing, corrupt, maps other categories, or
    holds a grid beyond ``limits`` (the limits live inputs have)."""
    path = Path(path)
    try:
        snapshot = read_sequence_bag(path)
    except BagError as exc:
        raise SnapshotError(str(exc)) from exc
    grid = snapshot.grid
    if (problem := limits.grid_problem(grid.width, grid.height, grid.resolution, grid.origin_x, grid.origin_y)) is not None:
        raise SnapshotError(f"{path}: grid refused: {problem}")
    if not np.isfinite(snapshot.poses).all():
        raise SnapshotError(f"{path}: poses are not finite")
    last_pose = snapshot.poses[-1, 1:3] if len(snapshot.poses) else None
    try:
        mapper.restore(snapshot.topo_map, grid, last_pose, updates=len(snapshot.poses))
    except MapperInputError as exc:
        raise SnapshotError(f"{path}: {exc}") from exc
    return snapshot
