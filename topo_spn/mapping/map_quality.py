"""Quality measures of a built map against its grid, the robot's path and a reference map.

Used by the tests and ``bench/mapper.py --quality``. They are independent of the mapper's
internals: edges are checked by dense sampling of the raw grid (not the mapper's exact cell
traversal), clearance by a full-resolution distance transform (not the pooled window).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from topo_spn.data.grid import FREE, OCCUPIED, OccupancyGrid
from topo_spn.data.sequence import Room, Sequence
from topo_spn.graph.topo_map import TopoMap
from topo_spn.mapping.labelling import label_places_from_rooms
from topo_spn.mapping.mapper import TopologicalMapper


def positions(topo_map: TopoMap) -> np.ndarray:
    return np.array([(p.x, p.y) for p in topo_map.places.values()], dtype=np.float64).reshape(-1, 2)


def median_nearest_neighbour(topo_map: TopoMap) -> float:
    """Median distance from each place to its nearest other place (places and placeholders)."""
    xy = positions(topo_map)
    if len(xy) < 2:
        return math.nan
    d, _ = cKDTree(xy).query(xy, k=2)
    return float(np.median(d[:, 1]))


def edges_crossing_occupied(topo_map: TopoMap, grid: OccupancyGrid, step: float | None = None) -> list[tuple[int, int]]:
    """Edges whose straight segment touches an occupied cell (sampled every ``step``,
    default a tenth of a cell)."""
    step = grid.resolution / 10.0 if step is None else step
    bad = []
    for a, b, _ in topo_map.edges():
        pa, pb = topo_map.places[a], topo_map.places[b]
        n = max(2, int(math.ceil(math.hypot(pb.x - pa.x, pb.y - pa.y) / step)) + 1)
        t = np.linspace(0.0, 1.0, n)
        row, col = grid.world_to_cell(pa.x + t * (pb.x - pa.x), pa.y + t * (pb.y - pa.y))
        inside = grid.in_bounds(row, col)
        if (grid.data[row[inside], col[inside]] == OCCUPIED).any():
            bad.append((a, b))
    return bad


def path_region(
    grid: OccupancyGrid, path: np.ndarray, radius: float, clearance: float, spacing: float = 0.1
) -> np.ndarray:
    """Points [N, 2] on a ``spacing`` lattice of the free space the robot passed: within
    ``radius`` of a path pose, in its line of sight, and at least ``clearance`` from any
    non-free cell (where a place can stand)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    lo = path.min(axis=0) - radius - 1.0
    hi = path.max(axis=0) + radius + 1.0
    (r0, r1), (c0, c1) = grid.world_to_cell(np.array([lo[0], hi[0]]), np.array([lo[1], hi[1]]))
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, grid.height), min(int(c1) + 1, grid.width)
    free = grid.data[r0:r1, c0:c1] == FREE
    dist = ndimage.distance_transform_edt(free) * grid.resolution

    def clear_at(xy: np.ndarray) -> np.ndarray:
        row, col = grid.world_to_cell(xy[..., 0], xy[..., 1])
        row, col = row - r0, col - c0
        ok = (row >= 0) & (row < free.shape[0]) & (col >= 0) & (col < free.shape[1])
        out = np.zeros(row.shape)
        out[ok] = dist[row[ok], col[ok]]
        return out

    offsets = np.arange(-radius, radius + 1e-9, spacing)
    ox, oy = np.meshgrid(offsets, offsets)
    disc = np.stack([ox.ravel(), oy.ravel()], axis=1)
    disc = disc[np.hypot(disc[:, 0], disc[:, 1]) <= radius]
    found: set[tuple[int, int]] = set()
    t = np.linspace(0.0, 1.0, int(math.ceil(radius / (grid.resolution / 2))) + 1)
    for pose in path:
        snapped = np.round((pose + disc) / spacing) * spacing
        ok = clear_at(snapped) >= clearance
        pts = snapped[ok]
        rays = pose + t[None, :, None] * (pts - pose)[:, None, :]
        seen = (clear_at(rays) > 0)[:, 1:].all(axis=1)  # the pose's own cell may be anything
        found.update(map(tuple, np.round(pts[seen] / spacing).astype(np.int64).tolist()))
    return np.array(sorted(found), dtype=np.float64).reshape(-1, 2) * spacing


def coverage(topo_map: TopoMap, region: np.ndarray, cover_radius: float) -> float:
    """Fraction of the region's points within ``cover_radius`` of some place."""
    if len(region) == 0:
        return math.nan
    xy = positions(topo_map)
    if len(xy) == 0:
        return 0.0
    d, _ = cKDTree(xy).query(region)
    return float(np.mean(d <= cover_radius))


def proportions(labels: Iterable[str]) -> dict[str, float]:
    counts = Counter(labels)
    total = sum(counts.values())
    return {k: v / total for k, v in sorted(counts.items())} if total else {}


def total_variation(p: dict[str, float], q: dict[str, float]) -> float:
    """½ Σ |p - q| over the union of categories (0: same proportions, 1: disjoint)."""
    return 0.5 * sum(abs(p.get(k, 0.0) - q.get(k, 0.0)) for k in set(p) | set(q))


@dataclass(frozen=True)
class RunReport:
    """The checks of one mapping run along a sequence (see :func:`map_sequence`)."""

    name: str
    places: int
    placeholders: int
    edges: int
    components: int
    median_nn: float
    reference_median_nn: float
    crossing_edges: int
    coverage: float
    proportions: dict[str, float]
    reference_proportions: dict[str, float]
    update_ms: np.ndarray

    @property
    def category_tv(self) -> float:
        return total_variation(self.proportions, self.reference_proportions)

    def summary(self) -> str:
        ms = self.update_ms
        return (
            f"{self.name}: {self.places} places ({self.placeholders} placeholders), {self.edges} edges, "
            f"{self.components} component(s); median NN {self.median_nn:.2f} m (reference "
            f"{self.reference_median_nn:.2f}); edges crossing occupied cells {self.crossing_edges}; "
            f"coverage {100 * self.coverage:.1f} %; category TV {self.category_tv:.3f}; "
            f"update {np.median(ms):.1f} ms median, {np.percentile(ms, 95):.1f} ms p95"
        )


def reference_labels(reference: TopoMap, rooms: Iterable[Room]) -> dict[int, str]:
    """The reference map's labels, places without one (synthetic floors' placeholders)
    labelled from the rooms by the same rule as the built map's."""
    from_rooms = label_places_from_rooms(reference, rooms)
    return {i: p.category or from_rooms[i] for i, p in reference.places.items()}


def robot_path(grid: OccupancyGrid, waypoints: np.ndarray, step: float) -> np.ndarray:
    """Positions [T, 2] of a robot driving straight from waypoint to waypoint, every ``step``
    metres at most, where the straight line crosses no occupied cell; elsewhere it jumps.

    COLD's pose stream is its places in scan order, ~1 m apart and up to 4.8 m where the
    robot turned a corner: a robot in between would have passed through the doorways, which
    matters for a mapper that places a visited place wherever the robot goes."""
    waypoints = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    out = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        length = float(np.hypot(*(b - a)))
        n = max(1, int(math.ceil(length / step)))
        t = np.linspace(0.0, 1.0, n + 1)[1:]
        dense = np.linspace(0.0, 1.0, max(2, int(math.ceil(length / (grid.resolution / 4))) + 1))
        row, col = grid.world_to_cell(a[0] + dense * (b[0] - a[0]), a[1] + dense * (b[1] - a[1]))
        inside = grid.in_bounds(row, col)
        clear = inside.all() and not (grid.data[row, col] == OCCUPIED).any()
        out.append(a + t[:, None] * (b - a) if clear else b[None])
    return np.vstack(out)


def map_sequence(
    sequence: Sequence, mapper: TopologicalMapper, step: float | None = 0.5, cover_radius: float | None = None
) -> RunReport:
    """Drive ``mapper`` along the sequence's poses over its grid (through
    :func:`robot_path` every ``step`` m; None: the poses as they are) and check the result
    against the sequence's own (reference) map: separation, edges through occupied cells,
    coverage of the free space within 1.5 m and sight of the path, and category proportions
    of the places labelled from the room outlines vs the reference map's labels."""
    config = mapper.config
    waypoints = sequence.poses[:, 1:3]
    path = waypoints if step is None else robot_path(sequence.grid, waypoints, step)
    times = []
    for position in path:
        start = time.perf_counter()
        mapper.update(sequence.grid, position)
        times.append(time.perf_counter() - start)
    built = mapper.topo_map
    region = path_region(sequence.grid, waypoints, radius=1.5, clearance=config.d_min)
    labels = label_places_from_rooms(built, sequence.rooms)
    reference = sequence.topo_map
    return RunReport(
        name=sequence.name,
        places=len(built),
        placeholders=sum(p.placeholder for p in built.places.values()),
        edges=built.num_edges,
        components=len(built.connected_components()),
        median_nn=median_nearest_neighbour(built),
        reference_median_nn=median_nearest_neighbour(reference),
        crossing_edges=len(edges_crossing_occupied(built, sequence.grid)),
        coverage=coverage(built, region, config.place_separation if cover_radius is None else cover_radius),
        proportions=proportions(labels.values()),
        reference_proportions=proportions(reference_labels(reference, sequence.rooms).values()),
        update_ms=1000.0 * np.array(times),
    )
