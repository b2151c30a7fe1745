"""The incremental topological mapper (thesis §3.2-3.3, DASH; docs/design.md §5), without ROS.

Each :meth:`TopologicalMapper.update` takes the latest occupancy grid (or a patch of it)
and the robot pose, and works only in a window around the robot:

1. *Revalidate* (only when the grid changed since a place was last checked): placeholders
   in the window whose location became occupied, unknown or closer to an obstacle than
   d_min (less one analysis cell of tolerance) are removed; the edges of the window's
   places are re-checked.
2. *Visit*: the robot is at the nearest place within ``reach_radius`` that it can see.
   A placeholder reached turns into a visited place, same id and position; with no place
   in reach, a visited place is created at the pose (stepped off clutter). When the
   current place changes, the previous and the new one are joined by a robot-path edge
   when the segment between them is clear and at most ``edge_max_length`` long (a pose
   stream may jump: COLD's place positions are up to 4.8 m apart); when it is not — the
   robot came round a door jamb, or the pose stream skipped — visited places along the
   shortest traversable path between the two bridge them (:meth:`TopologicalMapper._trace`).
3. *Placeholders*: new ones in the window, the mode of P(E|G) given the existing places
   (:mod:`topo_spn.mapping.placeholders`), from a Generator seeded with (seed, update
   number): the same inputs give the same map.
4. *Edges* of navigation affordance for the new and re-checked places
   (:mod:`topo_spn.mapping.edges`); robot-path edges are always kept. A new placeholder
   that no edge joins to the rest of the map is dropped again: a candidate the robot can
   see but that no path reaches (seen through glass, say) is no place to go to.
5. *Evidence*: a classifier's likelihoods for the current location multiply into the
   current place's ``evidence`` (in log space, normalised to sum to 1), so repeated visits
   accumulate.

Positions are world coordinates, so a grid that grows or moves its origin (as SLAM maps
do) needs no re-anchoring of the map; the window is cut from whatever grid is current.
Cost per update: O(window + places near the robot); nothing scans the whole grid or map
(a :class:`GridPatch` copies the grid once, the first time one arrives, to own it).

Bad input raises :class:`MapperInputError` (non-finite pose, wrong-length data, a patch that
does not fit, evidence of the wrong size) and leaves the map untouched; a pose outside the
grid or inside an occupied cell is skipped with the reason in :attr:`MapUpdate.skipped`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.data.grid import FREE, OCCUPIED, GridError, OccupancyGrid, grid_from_row_major
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.mapping.changes import ChangeLog, MapUpdate, copy_place
from topo_spn.mapping.config import MapperConfig
from topo_spn.mapping.edges import AffordanceSearch, affordance_ok, relative_neighbourhood_keep, segment_is_clear
from topo_spn.mapping.errors import MappingError
from topo_spn.mapping.local_grid import LocalGrid, extract_window
from topo_spn.mapping.placeholders import candidate_positions, line_of_sight, select_placeholders
from topo_spn.mapping.potentials import ExistenceField, existence_field
from topo_spn.mapping.spatial import SpatialIndex

logger = logging.getLogger(__name__)

_TILE = 1.0  # m: windows are cut around tiles of this size (see TopologicalMapper._analyse)


class MapperInputError(MappingError, ValueError):
    """An input the mapper cannot use; the map is unchanged."""


@dataclass(frozen=True)
class GridPatch:
    """A sub-rectangle of the current grid (same resolution, cells aligned with it), located
    by its origin: what map_msgs/OccupancyGridUpdate delivers between full maps."""

    grid: OccupancyGrid


@dataclass(frozen=True)
class InputLimits:
    """What the mapper accepts from other processes (defaults far beyond real buildings).

    Why: the analysis window is ``window_size / resolution`` cells a side, so a grid that
    claims 1e-4 m cells asked for 14.6 GiB, and origins of 1e20 m overflowed the cell
    arithmetic; a 20,000 x 20,000 grid is real but held 8 GB of temporaries."""

    min_resolution: float = 0.005  # m per cell
    max_resolution: float = 1.0
    max_cells: int = 400_000_000  # 20,000 x 20,000
    max_coordinate: float = 1e6  # m: |origin|, grid extent and poses

    def grid_problem(self, width: int, height: int, resolution: float, origin_x: float, origin_y: float) -> str | None:
        if not (math.isfinite(resolution) and self.min_resolution <= resolution <= self.max_resolution):
            return f"resolution {resolution} m is outside [{self.min_resolution}, {self.max_resolution}] m"
        if width * height > self.max_cells:
            return f"{width} x {height} cells exceed the limit of {self.max_cells}"
        corners = (origin_x, origin_y, origin_x + width * resolution, origin_y + height * resolution)
        if not all(math.isfinite(v) and abs(v) <= self.max_coordinate for v in corners):
            return f"grid origin ({origin_x}, {origin_y}) or extent lies beyond {self.max_coordinate} m"
        return None

    def pose_problem(self, x: float, y: float, orientation: tuple[float, float, float, float]) -> str | None:
        """Why a pose (position, quaternion x, y, z, w) is unusable: not finite, too far, or
        a quaternion that is not a unit rotation about z (a planar robot's)."""
        if not (math.isfinite(x) and math.isfinite(y) and abs(x) <= self.max_coordinate and abs(y) <= self.max_coordinate):
            return f"position ({x}, {y}) is not finite or beyond {self.max_coordinate} m"
        return planar_rotation_problem(orientation)


def planar_rotation_problem(q: tuple[float, float, float, float], tolerance: float = 1e-3) -> str | None:
    """Why quaternion ``q`` (x, y, z, w) is not a unit rotation about the z axis, or None."""
    if not all(math.isfinite(v) for v in q):
        return f"orientation {q} is not finite"
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > tolerance:
        return f"orientation {q} is not a unit quaternion (norm {norm:.4g})"
    if abs(q[0]) > tolerance or abs(q[1]) > tolerance:
        return f"orientation {q} rolls or pitches: a planar pose rotates about z only"
    return None


def grid_from_flat(
    data: Sequence[int] | np.ndarray,
    width: int,
    height: int,
    resolution: float,
    origin_x: float,
    origin_y: float,
    limits: InputLimits | None = None,
) -> OccupancyGrid:
    """The mapper's grid of row-major nav_msgs/OccupancyGrid data: checked against
    ``limits`` before anything is allocated, then thresholded by the one rule of
    :func:`topo_spn.data.grid.grid_from_row_major`; any problem is a :class:`MapperInputError`."""
    limits = limits or InputLimits()
    if (problem := limits.grid_problem(width, height, resolution, origin_x, origin_y)) is not None:
        raise MapperInputError(problem)
    try:
        return grid_from_row_major(data, width, height, resolution, origin_x, origin_y, thresholded=True)
    except GridError as exc:
        raise MapperInputError(str(exc)) from exc


class TopologicalMapper:
    """Builds a :class:`TopoMap` of places, placeholders and affordance edges (module doc)."""

    def __init__(self, categories: Iterable[str], config: MapperConfig | None = None) -> None:
        self.config = config or MapperConfig()
        self._grid: OccupancyGrid | None = None
        self._grid_owned = False  # True once patches were pasted into a private copy
        self._grid_version = 0
        self._next_id = 0
        self._analysis: tuple[tuple[int, int, int], LocalGrid, ExistenceField] | None = None
        self._adopt(TopoMap(tuple(categories)), updates=0)

    def _adopt(self, topo_map: TopoMap, updates: int) -> None:
        """Make ``topo_map`` the map, with what the mapper keeps beside it rebuilt from the
        map alone (a saved map holds no more): each edge is a feasible pair at its cost, an
        edge between two visited places a robot-path edge (kept, as the robot's path always
        is), and each place is revalidated the first time a window covers it again."""
        self._map = topo_map
        self._updates = updates  # seeds the placeholder selection of the next update
        self._current: int | None = None
        self._index = SpatialIndex(2.0 * self.config.place_separation)
        self._checked: dict[int, int] = {}  # place id -> grid version it was validated against
        self._feasible: dict[int, dict[int, float]] = {}  # affordance pairs before pruning
        self._path_edges: set[tuple[int, int]] = set()
        for place in topo_map.places.values():
            self._index.insert(place.id, place.x, place.y)
            self._checked[place.id] = self._grid_version - 1
            self._feasible[place.id] = {}
        for a, b, cost in topo_map.edges():
            self._feasible[a][b] = self._feasible[b][a] = cost
            if not (topo_map.places[a].placeholder or topo_map.places[b].placeholder):
                self._path_edges.add((a, b))

    # ------------------------------------------------------------------ restore / reset
    def restore(
        self, topo_map: TopoMap, grid: OccupancyGrid, pose: Sequence[float] | None = None, updates: int = 0
    ) -> None:
        """Resume mapping from a saved map and its grid (the map is taken, not copied).

        New place ids continue after the map's largest; ``pose`` (x, y[, yaw]), the robot's
        last, makes the nearest visited place within reach the current one, so that the next
        move joins it by a path edge; ``updates`` is how many updates built the map (the
        seed of the next placeholder selection, as if mapping had not stopped). Raises
        :class:`MapperInputError`, the mapper unchanged, for a map over other categories."""
        if tuple(topo_map.categories) != self._map.categories:
            raise MapperInputError(
                f"the map's categories ({', '.join(topo_map.categories)}) are not this mapper's ({', '.join(self._map.categories)})"
            )
        xy = None if pose is None else _parse_pose(pose)
        self._grid, self._grid_owned = grid, False
        self._grid_version += 1
        self._adopt(topo_map, updates)
        self._next_id = max(topo_map.places, default=-1) + 1
        if xy is not None:
            ids, _ = self._index.near(xy[0], xy[1], self.config.reach_radius)
            self._current = next((i for i in ids if not topo_map.places[i].placeholder), None)

    def reset(self) -> None:
        """Forget the map and start an empty one. The grid stays (map_server sends it only
        once); the revision goes on from the old map's, so that subscribers see a newer
        map, and so do place ids, so that no id ever names two places."""
        self._adopt(TopoMap(self._map.categories, revision=self._map.revision + 1), updates=0)

    # ------------------------------------------------------------------ queries
    @property
    def topo_map(self) -> TopoMap:
        """The map (mutated by updates; copy it to keep a snapshot)."""
        return self._map

    @property
    def grid(self) -> OccupancyGrid | None:
        return self._grid

    @property
    def current_place(self) -> int | None:
        return self._current

    # ------------------------------------------------------------------ update
    def update(
        self,
        grid: OccupancyGrid | GridPatch | None,
        pose: Sequence[float] | np.ndarray,
        evidence: Sequence[float] | np.ndarray | None = None,
    ) -> MapUpdate:
        """One mapping step; ``grid`` None keeps the current grid, ``pose`` is (x, y[, yaw])."""
        x, y = _parse_pose(pose)
        likelihoods = None if evidence is None else self._parse_evidence(evidence)
        self._ingest(grid)
        assert self._grid is not None
        if reason := self._pose_problem(x, y):
            logger.warning("topological mapper skipped an update: %s", reason)
            return MapUpdate(revision=self._map.revision, current_place=self._current, skipped=reason)

        self._updates += 1
        log = ChangeLog(self._map)
        local, field = self._analyse(x, y)
        to_check = self._revalidate(local, field, x, y, log)
        self._current, created = self._visit(local, field, x, y, log)
        to_check |= created
        new_placeholders = self._add_placeholders(local, field, x, y, log)
        to_check |= new_placeholders
        self._update_edges(local, field, to_check, log)
        self._drop_unconnected(new_placeholders, log)
        if likelihoods is not None:
            self._attach_evidence(self._current, likelihoods, log)
        return log.result(self._current)

    # ------------------------------------------------------------------ inputs
    def _parse_evidence(self, evidence: Sequence[float] | np.ndarray) -> np.ndarray:
        values = np.asarray(evidence, dtype=np.float64)
        n = len(self._map.categories)
        if values.shape != (n,):
            raise MapperInputError(f"evidence has shape {values.shape}; expected ({n},), one value per category")
        if not np.all(np.isfinite(values)) or np.any(values < 0) or not np.any(values > 0):
            raise MapperInputError("evidence must be finite, >= 0 and not all zero")
        return values

    def _ingest(self, grid: OccupancyGrid | GridPatch | None) -> None:
        if grid is None:
            if self._grid is None:
                raise MapperInputError("no occupancy grid received yet")
        elif isinstance(grid, OccupancyGrid):
            if grid is not self._grid:
                self._grid, self._grid_owned = grid, False
                self._grid_version += 1
        elif isinstance(grid, GridPatch):
            self._paste(grid.grid)
        else:
            raise MapperInputError(f"expected an OccupancyGrid or GridPatch, got {type(grid).__name__}")

    def _paste(self, patch: OccupancyGrid) -> None:
        base = self._grid
        if base is None:
            raise MapperInputError("a grid patch arrived before any full grid")
        if abs(patch.resolution - base.resolution) > 1e-9 * base.resolution:
            raise MapperInputError(f"patch resolution {patch.resolution} differs from the grid's {base.resolution}")
        col_f = (patch.origin_x - base.origin_x) / base.resolution
        row_f = (patch.origin_y - base.origin_y) / base.resolution
        col, row = round(col_f), round(row_f)
        if abs(col - col_f) > 1e-6 or abs(row - row_f) > 1e-6:
            raise MapperInputError("patch origin is not aligned with the grid's cells")
        if row < 0 or col < 0 or row + patch.height > base.height or col + patch.width > base.width:
            raise MapperInputError(
                f"patch {patch.width} x {patch.height} at cell ({col}, {row}) does not fit the "
                f"{base.width} x {base.height} grid (send a full grid when the map grows)"
            )
        if not self._grid_owned:
            base = OccupancyGrid(base.data.copy(), base.resolution, base.origin_x, base.origin_y)
            self._grid, self._grid_owned = base, True
        base.data[row : row + patch.height, col : col + patch.width] = patch.data
        self._grid_version += 1

    def _pose_problem(self, x: float, y: float) -> str | None:
        grid = self._grid
        assert grid is not None
        row, col = grid.world_to_cell(x, y)
        if not grid.in_bounds(row, col):
            return f"pose ({x:.2f}, {y:.2f}) is outside the grid"
        if grid.data[row, col] == OCCUPIED:
            return f"pose ({x:.2f}, {y:.2f}) is in an occupied cell"
        return None

    # ------------------------------------------------------------------ steps
    def _analyse(self, x: float, y: float) -> tuple[LocalGrid, ExistenceField]:
        """The window and its potentials around the robot's tile: windows are centred on a
        lattice of ``_TILE`` m squares and cover the robot's whole tile, so consecutive poses
        in one tile on an unchanged grid reuse the last analysis."""
        config = self.config
        key = (math.floor(x / _TILE), math.floor(y / _TILE), self._grid_version)
        if self._analysis is None or self._analysis[0] != key:
            assert self._grid is not None
            half = config.window_size / 2.0 + config.margin + _TILE / 2.0
            local = extract_window(
                self._grid, (key[0] + 0.5) * _TILE, (key[1] + 0.5) * _TILE, half, config.cell_size, config.free_fraction
            )
            self._analysis = (key, local, existence_field(local, config))
        return self._analysis[1], self._analysis[2]

    def _window_places(self, x: float, y: float, extra: float) -> tuple[list[int], np.ndarray]:
        half = self.config.window_size / 2.0 + extra
        return self._index.in_box(x - half, y - half, x + half, y + half)

    def _revalidate(self, local: LocalGrid, field: ExistenceField, x: float, y: float, log: ChangeLog) -> set[int]:
        """Step 1; returns the surviving places whose edges need re-checking."""
        ids, xy = self._window_places(x, y, 0.0)
        stale = [(i, p) for i, p in zip(ids, xy) if self._checked[i] < self._grid_version]
        if not stale:
            return set()
        recheck: set[int] = set()
        positions = np.array([p for _, p in stale])
        row, col = local.to_cell(positions)
        # Invalid: the cell itself is no longer free, or clearance fell below d_min by more
        # than the pooling's error (one cell: a grid with a new origin pools differently).
        invalid = (local.fine_state(positions) != FREE) | (field.clearance[row, col] < self.config.d_min - local.cell)
        for (place_id, _), bad in zip(stale, invalid):
            if self._map.places[place_id].placeholder and bad:
                recheck.update(self._feasible.get(place_id, ()))
                self._remove_place(place_id, log)
            else:
                self._checked[place_id] = self._grid_version
                recheck.add(place_id)
        return {i for i in recheck if i in self._map}

    def _visit(
        self, local: LocalGrid, field: ExistenceField, x: float, y: float, log: ChangeLog
    ) -> tuple[int, set[int]]:
        """Step 2: the current place and the visited places created.

        The robot is at the nearest place in reach that it sees (line of sight through free
        analysis cells, its own surroundings exempt: a pose next to clutter still sees the
        place half a metre away; a wall between them blocks), else at a new place at its pose
        (moved off clutter, see :meth:`_standing_point`).
        When the current place changes, a robot-path edge joins the previous one to it. If
        no edge can join the two — the robot came round a door jamb, or the pose stream
        jumped — the robot passed in between: visited places along the shortest traversable
        path (:meth:`_trace`) keep its path a chain of edges."""
        robot = np.array([x, y])
        ids, xy = self._index.near(x, y, self.config.reach_radius)
        visible = line_of_sight(local, robot, xy, skip=max(self.config.robot_radius, local.cell))
        created: set[int] = set()
        if visible.any():
            current = int(np.asarray(ids)[visible][0])
            place = self._map.places[current]
            if place.placeholder:
                visited = copy_place(place)
                visited.placeholder = False
                log.update_place(visited)
        else:
            sx, sy = self._standing_point(local, field, robot)
            current = self._new_place(sx, sy, placeholder=False, log=log)
            created.add(current)
        previous = self._current if self._current in self._map else None
        if previous is not None and previous != current:
            chain = [] if self._linked(local, previous, current) else self._trace(local, field, previous, current, log)
            created.update(chain)
            stops = [previous, *chain, current]
            for a, b in zip(stops[:-1], stops[1:]):
                self._add_path_edge(local, a, b)
        return current, created

    def _standing_point(self, local: LocalGrid, field: ExistenceField, robot: np.ndarray) -> tuple[float, float]:
        """Where a new visited place goes: the robot's position, unless the robot stands by
        clutter (clearance < robot_radius: a chair leg 5 cm away would block every edge of
        the place); then the nearest cell centre in sight, within half the reach radius,
        that has that clearance."""
        row, col = local.to_cell(robot)
        if field.clearance[row[0], col[0]] >= self.config.robot_radius:
            return float(robot[0]), float(robot[1])
        radius = 0.5 * self.config.reach_radius
        n = int(math.ceil(radius / local.cell))
        height, width = local.shape
        rr, cc = np.meshgrid(
            np.arange(max(int(row[0]) - n, 0), min(int(row[0]) + n + 1, height)),
            np.arange(max(int(col[0]) - n, 0), min(int(col[0]) + n + 1, width)),
            indexing="ij",
        )
        rr, cc = rr.ravel(), cc.ravel()
        centres = local.cell_centres(rr, cc)
        distance = np.hypot(*(centres - robot).T)
        ok = (distance <= radius) & (field.clearance[rr, cc] >= self.config.robot_radius)
        ok &= local.fine_state(centres) == FREE
        for i in np.flatnonzero(ok)[np.argsort(distance[ok], kind="stable")]:
            if line_of_sight(local, robot, centres[i : i + 1], skip=local.cell)[0]:
                return float(centres[i, 0]), float(centres[i, 1])
        return float(robot[0]), float(robot[1])

    def _linked(self, local: LocalGrid, a: int, b: int) -> bool:
        return b in self._feasible[a] or self._joinable(local, self._position(a), self._position(b))

    def _trace(self, local: LocalGrid, field: ExistenceField, a: int, b: int, log: ChangeLog) -> list[int]:
        """Visited places along the shortest traversable path from place a to place b, each
        joinable to the one before and at most d_n on from it, so that robot-path edges can
        join a to b (see :meth:`_visit`). [] when there is no such path in the window."""
        config = self.config
        pa, pb = self._position(a), self._position(b)
        if not (local.contains(pa[None])[0] and local.contains(pb[None])[0]):
            return []
        search = AffordanceSearch(local, field, config, np.array([pa, pb]))
        limit = config.detour_factor * float(np.hypot(*(pa - pb))) + config.edge_max_length
        path = search.path(pa, pb, limit)
        if path is None:
            return []
        stops: list[int | np.ndarray] = []  # an existing place on the way, or a new position
        here, i = pa, 0
        while not self._joinable(local, here, pb):
            # The farthest path point within d_n that the current stop sees.
            ahead = [j for j in range(i + 1, len(path) - 1) if np.hypot(*(path[j] - here)) <= config.place_separation]
            reach = [j for j in ahead if self._joinable(local, here, path[j])]
            if not reach or len(stops) >= 4 * int(math.ceil(limit / config.place_separation)):
                return []
            # Not right next to b (which the step could not join): a place there is a twin.
            apart = [j for j in reach if np.hypot(*(path[j] - pb)) >= 0.5 * config.reach_radius]
            i = (apart or reach)[-1]
            ids, xy = self._index.near(path[i][0], path[i][1], 0.5 * config.reach_radius)
            known = [(j, q) for j, q in zip(ids, xy) if j not in (a, b) and self._joinable(local, here, q)]
            stops.append(known[0][0] if known else path[i])
            here = known[0][1] if known else path[i]
        return [
            stop if isinstance(stop, int) else self._new_place(float(stop[0]), float(stop[1]), False, log)
            for stop in stops
        ]

    def _joinable(self, local: LocalGrid, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether a path edge could join positions a and b."""
        return bool(np.hypot(*(a - b)) <= self.config.edge_max_length) and segment_is_clear(local, a, b)

    def _add_placeholders(
        self, local: LocalGrid, field: ExistenceField, x: float, y: float, log: ChangeLog
    ) -> set[int]:
        """Step 3; returns the new placeholders' ids."""
        config = self.config
        _, near_xy = self._window_places(x, y, 2.0 * config.interaction_range)
        robot = np.array([x, y])
        candidates, log_phi = candidate_positions(local, field, robot, near_xy, config)
        rng = np.random.default_rng([config.seed, self._updates])
        chosen = select_placeholders(candidates, log_phi, near_xy, config, rng)
        return {self._new_place(float(px), float(py), placeholder=True, log=log) for px, py in candidates[chosen]}

    def _add_path_edge(self, local: LocalGrid, a: int, b: int) -> None:
        pa, pb = self._position(a), self._position(b)
        if self._joinable(local, pa, pb):
            self._path_edges.add((min(a, b), max(a, b)))
            self._feasible[a][b] = self._feasible[b][a] = float(np.hypot(*(pa - pb)))

    def _update_edges(self, local: LocalGrid, field: ExistenceField, to_check: set[int], log: ChangeLog) -> None:
        """Step 4: re-evaluate the pairs of the places in ``to_check``, then prune and sync."""
        config = self.config
        touched: set[int] = set(to_check)
        if self._current is not None:
            touched.add(self._current)  # a new path edge may prune or be pruned
        sources = sorted(i for i in to_check if i in self._map)
        partners: list[list[int]] = []
        for place_id in sources:
            p = self._position(place_id)
            ids, xy = self._index.near(p[0], p[1], config.edge_max_length)
            inside = local.contains(xy)
            partners.append([i for i, ok in zip(ids, inside) if ok and i != place_id])
        if sources:
            anchors = np.array([self._position(i) for i in {*sources, *(j for js in partners for j in js)}])
            search = AffordanceSearch(local, field, config, anchors)
            src_xy = np.array([self._position(i) for i in sources])
            targets = [np.array([self._position(j) for j in js]).reshape(-1, 2) for js in partners]
            paths = search.path_lengths(src_xy, targets)
            done: set[tuple[int, int]] = set()
            for a, pa, js, lengths in zip(sources, src_xy, partners, paths):
                for b, path in zip(js, lengths):
                    key = (min(a, b), max(a, b))
                    if key in done or key in self._path_edges:
                        continue
                    done.add(key)
                    pb = self._position(b)
                    euclid = float(np.hypot(*(pa - pb)))
                    if b in self._feasible[a]:  # re-check: only what makes an edge wrong removes it
                        affords = bool(np.isfinite(path)) and segment_is_clear(local, pa, pb, pooled=False)
                    else:
                        affords = bool(np.isfinite(path)) and affordance_ok(euclid, path, config, local.cell)
                        affords = affords and segment_is_clear(local, pa, pb)
                    if affords:
                        self._feasible[a][b] = self._feasible[b][a] = max(euclid, float(path))
                    else:
                        self._feasible[a].pop(b, None)
                        self._feasible[b].pop(a, None)
                    touched.update(key)
        self._sync_edges(touched, log)

    def _sync_edges(self, touched: set[int], log: ChangeLog) -> None:
        """Make the map's edges at ``touched`` places (and their feasible neighbours, whose
        pruning may depend on them) the pruned feasible set."""
        around = set(touched)
        for i in touched:
            around.update(self._feasible.get(i, ()))
        pairs: set[tuple[int, int]] = set()
        for i in around:
            if i not in self._map:
                continue
            pairs.update((min(i, j), max(i, j)) for j in self._feasible[i])
            pairs.update((min(i, j), max(i, j)) for j in self._map.adjacency[i])
        for a, b in sorted(pairs):
            cost = self._feasible[a].get(b)
            keep = cost is not None and (
                (a, b) in self._path_edges or relative_neighbourhood_keep(self._feasible, a, b)
            )
            present = self._map.adjacency[a].get(b)
            if keep and present != cost:
                log.add_edge(a, b, cost)
            elif not keep and present is not None:
                log.remove_edge(a, b)

    def _drop_unconnected(self, new_ids: set[int], log: ChangeLog) -> None:
        """Remove the new placeholders that no chain of edges joins to an older place. (They
        have no feasible pair with an older place either: pruning never disconnects.)"""
        reached = [i for i in new_ids if any(j not in new_ids for j in self._map.adjacency[i])]
        seen = set(reached)
        while reached:
            for j in self._map.adjacency[reached.pop()]:
                if j in new_ids and j not in seen:
                    seen.add(j)
                    reached.append(j)
        for place_id in sorted(new_ids - seen):
            self._remove_place(place_id, log)

    def _attach_evidence(self, place_id: int, likelihoods: np.ndarray, log: ChangeLog) -> None:
        """Step 5: evidence_new ∝ evidence_old · likelihoods (log space, normalised)."""
        place = copy_place(self._map.places[place_id])
        tiny = np.finfo(np.float64).tiny
        log_ev = np.log(np.maximum(likelihoods, tiny))
        if place.evidence is not None:
            log_ev = log_ev + np.log(np.maximum(place.evidence, tiny))
        ev = np.exp(log_ev - log_ev.max())
        place.evidence = ev / ev.sum()
        log.update_place(place)

    # ------------------------------------------------------------------ bookkeeping
    def _position(self, place_id: int) -> np.ndarray:
        place = self._map.places[place_id]
        return np.array([place.x, place.y])

    def _new_place(self, x: float, y: float, placeholder: bool, log: ChangeLog) -> int:
        place_id = self._next_id
        self._next_id += 1
        log.add_place(Place(place_id, x, y, placeholder=placeholder))
        self._index.insert(place_id, x, y)
        self._checked[place_id] = self._grid_version
        self._feasible[place_id] = {}
        return place_id

    def _remove_place(self, place_id: int, log: ChangeLog) -> None:
        for nbr in self._feasible.pop(place_id):
            del self._feasible[nbr][place_id]
            self._path_edges.discard((min(place_id, nbr), max(place_id, nbr)))
        self._index.remove(place_id)
        del self._checked[place_id]
        log.remove_place(place_id)


def _parse_pose(pose: Sequence[float] | np.ndarray) -> tuple[float, float]:
    try:
        values = np.asarray(pose, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise MapperInputError(f"pose must be numbers (x, y[, yaw]): {exc}") from None
    if values.size not in (2, 3):
        raise MapperInputError(f"pose must be (x, y) or (x, y, yaw), got {values.size} values")
    if not np.all(np.isfinite(values)):
        raise MapperInputError(f"pose has non-finite values: {values.tolist()}")
    return float(values[0]), float(values[1])

