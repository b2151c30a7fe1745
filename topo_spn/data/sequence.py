"""A recorded sequence: what one rosbag2 training/evaluation bag holds (docs/design.md §7).

The same dataclass comes out of the COLD importer, the synthetic floor generator and the
bag reader, so everything downstream (training, evaluation, the demo) sees one shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from topo_spn.data.grid import OccupancyGrid
from topo_spn.graph.topo_map import TopoMap


@dataclass
class Room:
    """An annotated room: id (e.g. ``4-1PO-2``), raw category label, outline polygon [K, 2] (m)."""

    id: str
    category: str
    outline: np.ndarray


@dataclass
class Sequence:
    """One sequence of a building.

    ``poses`` is [T, 4] rows of (time s, x m, y m, yaw rad) in the map frame.
    ``topo_map`` is labelled with *raw* labels (its categories are the raw label vocabulary);
    a :class:`~topo_spn.graph.categories.CategorySet` maps it to classes.
    """

    name: str
    grid: OccupancyGrid
    poses: np.ndarray
    topo_map: TopoMap
    rooms: list[Room] = field(default_factory=list)
