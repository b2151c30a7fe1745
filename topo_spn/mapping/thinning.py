"""Which poses of a stream the mapper is updated at: one rule, :attr:`MapperConfig.min_update_distance`.

A pose stream (10 Hz, centimetres apart) holds far more poses than the map needs, and
each update costs a window analysis. A pose is mapped when it lies at least
``min_update_distance`` in a straight line from the last mapped one, the rule the live
``topo_mapper`` node applies to its ``min_update_distance`` parameter, so that the offline
mapper (:mod:`topo_spn.mapping.offline`) and the quality measures
(:mod:`topo_spn.mapping.evaluation`) see the poses a robot's node would map.
"""

from __future__ import annotations

import numpy as np


def thin_path(path: np.ndarray, min_distance: float) -> np.ndarray:
    """The positions [T, 2] of ``path`` [N, 2] to map: each at least ``min_distance`` from the
    previous one kept (module docstring), the first and the last always (a recorded tour
    ends where the robot stopped, which the map must include)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return path
    keep = [0]
    for i in range(1, len(path)):
        if np.hypot(*(path[i] - path[keep[-1]])) >= min_distance:
            keep.append(i)
    if keep[-1] != len(path) - 1:
        keep.append(len(path) - 1)
    return path[keep]
