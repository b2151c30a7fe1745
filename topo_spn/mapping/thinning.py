"""Which poses of a stream the mapper is updated at: one rule, :attr:`MapperConfig.min_update_distance`.

A pose stream (10 Hz, centimetres apart) holds far more poses than the map needs, and
each update costs a window analysis. A pose is mapped when it lies at least
``min_update_distance`` in a straight line from the last mapped one (:func:`far_enough`):
the live ``topo_mapper`` node applies it to each pose it receives, :func:`thin_path` to a
recorded path, so that the offline mapper (:mod:`topo_spn.mapping.offline`) and the quality
measures (:mod:`topo_spn.mapping.map_quality`) see the poses a robot's node would map at
the same distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def far_enough(last: Sequence[float] | None, position: Sequence[float], min_distance: float) -> bool:
    """Whether the pose at ``position`` (x, y) is mapped, given the last mapped one at
    ``last`` (None: nothing mapped yet, so it is)."""
    return last is None or math.hypot(position[0] - last[0], position[1] - last[1]) >= min_distance


def thin_path(path: np.ndarray, min_distance: float) -> np.ndarray:
    """The positions [T, 2] of ``path`` [N, 2] to map: each one :func:`far_enough` from the
    previous one kept, the first and the last always (a recorded tour ends where the robot
    stopped, which the map must include)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return path
    keep = [0]
    for i in range(1, len(path)):
        if far_enough(path[keep[-1]], path[i], min_distance):
            keep.append(i)
    if keep[-1] != len(path) - 1:
        keep.append(len(path) - 1)
    return path[keep]
