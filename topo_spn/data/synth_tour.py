"""The robot's tour of a synthetic floor: along the corridors, into the visited rooms and back.

The tour is planned on the plan's geometry rather than searched on the grid: the corridor
centre line is free by construction, a door excursion runs straight from the centre line
through the middle of the door gap, and inside a room the robot drives a loop inset from the
walls (rooms are convex rectangles). Furniture is added afterwards around the tour, so the
tour keeps its clearance. Poses are then sampled at a fixed rate, driving at constant speed
and turning on the spot at corners, as a differential-drive robot does.
"""

from __future__ import annotations

import numpy as np

from topo_spn.data.synth_layout import FloorPlan, PlanRoom, Rect

# Below this a room loop's side collapses to a line through the room's middle (m).
_MIN_LOOP_SIDE = 1.0


def tour_waypoints(plan: FloorPlan, entry_depth: float, room_inset: float) -> np.ndarray:
    """Waypoints [K, 2]: the corridor path with an excursion into every visited room,
    taken in the order the path passes the rooms' doors."""
    path = plan.corridor_path
    if plan.closed:
        path = np.vstack([path, path[:1]])
    excursions = []
    for room in plan.rooms:
        if room.visited:
            segment, t, foot = _project(path, np.array([room.door.x, room.door.y]))
            excursions.append((segment, t, foot, room))
    excursions.sort(key=lambda e: (e[0], e[1]))
    points: list[np.ndarray] = []
    next_excursion = 0
    for segment in range(len(path) - 1):
        points.append(path[segment])
        while next_excursion < len(excursions) and excursions[next_excursion][0] == segment:
            _, _, foot, room = excursions[next_excursion]
            points.extend(_excursion(foot, room, plan.wall_thickness, entry_depth, room_inset))
            next_excursion += 1
    points.append(path[-1])
    return np.array(points)


def _project(path: np.ndarray, point: np.ndarray) -> tuple[int, float, np.ndarray]:
    """(segment index, parameter along it, foot point) of the path point nearest ``point``."""
    a, b = path[:-1], path[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0.0, 1.0)
    feet = a + t[:, None] * d
    best = int(np.argmin(np.linalg.norm(feet - point, axis=1)))
    return best, float(t[best]), feet[best]


def _excursion(
    foot: np.ndarray, room: PlanRoom, wall: float, entry_depth: float, room_inset: float
) -> list[np.ndarray]:
    """From the corridor through the door into the room, a loop inside (unless the robot
    only peeks in), and back out."""
    door = np.array([room.door.x, room.door.y])
    inner = room.rect.inset(wall / 2)
    depth = inner.height if room.door.normal[0] == 0 else inner.width
    entry = door + np.array(room.door.normal) * min(entry_depth, depth / 2)
    if room.visit == "peek":
        return [foot, door, entry, door, foot]
    dx = min(room_inset, inner.width / 2)
    dy = min(room_inset, inner.height / 2)
    core = inner.inset(dx, dy)
    cx, cy = core.center
    if core.width < _MIN_LOOP_SIDE:
        core = Rect(cx, core.y0, cx, core.y1)
    if core.height < _MIN_LOOP_SIDE:
        core = Rect(core.x0, cy, core.x1, cy)
    loop = _without_repeats(core.polygon())
    first = int(np.argmin(np.linalg.norm(loop - entry, axis=1)))
    loop = np.roll(loop, -first, axis=0)
    if len(loop) > 1:
        loop = np.vstack([loop, loop[:1]])
    return [foot, door, entry, *loop, entry, door, foot]


def _without_repeats(points: np.ndarray) -> np.ndarray:
    """Points without consecutive repeats (a collapsed loop's corners coincide)."""
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9
    return points[keep]


def sample_poses(waypoints: np.ndarray, speed: float, turn_rate: float, rate: float) -> np.ndarray:
    """Poses [T, 4] (t, x, y, yaw) at ``rate`` Hz from t = 0: drive each leg at ``speed``
    (m/s) facing along it, turn on the spot at ``turn_rate`` (rad/s) between legs."""
    points = _without_repeats(np.asarray(waypoints, dtype=np.float64))
    legs = np.diff(points, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    headings = np.arctan2(legs[:, 1], legs[:, 0])
    turns = np.angle(np.exp(1j * np.diff(headings)))  # signed, in (-pi, pi]
    # Keyframes: leave point k facing leg k, arrive at point k+1, turn towards leg k+1.
    times, xy, yaw = [0.0], [points[0]], [headings[0]]
    for k, length in enumerate(lengths):
        times.append(times[-1] + length / speed)
        xy.append(points[k + 1])
        yaw.append(yaw[-1])
        if k < len(turns):
            times.append(times[-1] + abs(turns[k]) / turn_rate)
            xy.append(points[k + 1])
            yaw.append(yaw[-1] + turns[k])
    times_arr, xy_arr = np.array(times), np.array(xy)
    t = np.arange(0.0, times_arr[-1] + 1e-9, 1.0 / rate)
    x = np.interp(t, times_arr, xy_arr[:, 0])
    y = np.interp(t, times_arr, xy_arr[:, 1])
    theta = np.angle(np.exp(1j * np.interp(t, times_arr, np.array(yaw))))
    return np.column_stack([t, x, y, theta])
