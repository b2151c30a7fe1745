"""Range scans around places: cast on an occupancy grid, or resampled from a real laser.

The classifier describes a place by what a 360-degree range sensor standing there would
see, so one model serves both sources:

* :func:`cast_scans` marches rays over a ROS occupancy grid (SLAM maps, COLD's floor
  plans, synthetic floors) to the first occupied cell or into unknown space;
* :func:`resample_laser_scan` turns a ``sensor_msgs/LaserScan`` into the same rays.

Rays are ``num_rays`` directions ``2 pi i / num_rays`` (map frame for cast scans, sensor
frame for real ones: the features are rotation invariant, so the frame does not matter).
Each ray records why it ended (:class:`RayEnd`): a real laser sees no unknown space, so the
features only use "open" (unknown or max range) against "occupied".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from topo_spn.classifier.errors import ClassifierError
from topo_spn.data.grid import OCCUPIED, OCCUPIED_THRESHOLD, OccupancyGrid

# Samples (rays x steps) marched per block: bounds the temporaries (~8 MB per float array)
# while keeping numpy's per-call overhead small.
_BLOCK_SAMPLES = 1 << 20
_MIN_BLOCK_STEPS, _MAX_BLOCK_STEPS = 16, 512
_PLACES_PER_CHUNK = 512  # places cast together; more only grows the temporaries


class ScanError(ClassifierError):
    """Bad scan input: positions, laser fields or scan settings."""


class RayEnd(IntEnum):
    """Why a ray stopped."""

    OCCUPIED = 0  # an occupied cell (or a laser return)
    UNKNOWN = 1  # unknown space, or the grid's edge
    MAX_RANGE = 2  # nothing within the maximum range


@dataclass(frozen=True)
class ScanConfig:
    """The rays of a scan.

    ``num_rays`` must be a multiple of 4: the chord features pair each ray with the opposite
    and the perpendicular one. ``unknown_depth``: a ray ends in unknown space only after this
    much of it in a row, so the isolated unknown pixels inside rooms of SLAM maps (~3 % of
    COLD's free space) do not cut rays short; it then ends where that unknown began.
    ``step_fraction``: the march's step in grid cells (half a cell cannot jump a wall one
    cell thick, except across its corners).
    """

    num_rays: int = 72
    max_range: float = 8.0
    unknown_depth: float = 0.1
    step_fraction: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.num_rays, int) or self.num_rays < 4 or self.num_rays % 4:
            raise ScanError(f"num_rays must be a positive multiple of 4, got {self.num_rays!r}")
        if not (math.isfinite(self.max_range) and self.max_range > 0):
            raise ScanError(f"max_range must be positive, got {self.max_range}")
        if not (math.isfinite(self.unknown_depth) and self.unknown_depth >= 0):
            raise ScanError(f"unknown_depth must be >= 0, got {self.unknown_depth}")
        if not (math.isfinite(self.step_fraction) and 0 < self.step_fraction <= 1):
            raise ScanError(f"step_fraction must be in (0, 1], got {self.step_fraction}")

    def angles(self) -> np.ndarray:
        """Ray directions [R] (rad)."""
        return 2 * np.pi * np.arange(self.num_rays) / self.num_rays


@dataclass(frozen=True)
class Scan:
    """``ranges`` [N, R] (m, at most ``max_range``) and ``ends`` [N, R] (:class:`RayEnd` codes)
    of N scans."""

    ranges: np.ndarray
    ends: np.ndarray
    max_range: float

    def __post_init__(self) -> None:
        if self.ranges.ndim != 2 or self.ends.shape != self.ranges.shape:
            raise ScanError(
                f"scan ranges and ends must be equal [N, R] arrays, got {self.ranges.shape}, {self.ends.shape}"
            )
        if not (np.isfinite(self.ranges).all() and self.ranges.min(initial=0) >= 0):
            raise ScanError("scan ranges must be finite and non-negative")
        if self.ranges.max(initial=0) > self.max_range:
            raise ScanError(f"scan ranges must not exceed the max range {self.max_range} m")

    @property
    def num_scans(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def num_rays(self) -> int:
        return int(self.ranges.shape[1])

    def subset(self, keep: np.ndarray) -> Scan:
        """The scans selected by a boolean mask or index array."""
        return Scan(self.ranges[keep], self.ends[keep], self.max_range)

    def scaled(self, factor: float) -> Scan:
        """The scans of the same surroundings ``factor`` times as large: ranges scaled, those
        pushed past the maximum range become max-range rays, and max-range rays stay so (they
        saw nothing within the range, and still see nothing within it)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ScanError(f"scale factor must be positive, got {factor}")
        open_ray = (self.ends == RayEnd.MAX_RANGE) | (self.ranges * factor > self.max_range)
        ranges = np.where(open_ray, self.max_range, self.ranges * factor)
        return Scan(ranges, np.where(open_ray, RayEnd.MAX_RANGE, self.ends).astype(np.int8), self.max_range)

    @staticmethod
    def concatenate(scans: Sequence[Scan]) -> Scan:
        """One scan batch of several with the same maximum range."""
        if not scans or len({s.max_range for s in scans}) != 1:
            raise ScanError("concatenate needs at least one scan batch, all with the same max_range")
        return Scan(
            np.concatenate([s.ranges for s in scans]), np.concatenate([s.ends for s in scans]), scans[0].max_range
        )


_FREE_CODE = -1  # a cell code beside RayEnd's: the ray goes on


def _cell_codes() -> np.ndarray:
    """The code of every int8 grid value, indexed by the value's byte (value & 0xFF): free
    below the occupied threshold, occupied from it to 100, unknown otherwise (negative
    values, and the 101..127 that nav_msgs does not define)."""
    values = np.arange(256).astype(np.uint8).view(np.int8).astype(np.int64)
    codes = np.full(256, RayEnd.UNKNOWN, dtype=np.int8)
    codes[(values >= 0) & (values < OCCUPIED_THRESHOLD)] = _FREE_CODE
    codes[(values >= OCCUPIED_THRESHOLD) & (values <= OCCUPIED)] = RayEnd.OCCUPIED
    return codes


_CODES = _cell_codes()


def check_positions(positions: np.ndarray) -> np.ndarray:
    """``positions`` as a finite float64 [N, 2] array, else a :class:`ScanError`."""
    array = np.asarray(positions, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ScanError(f"positions must be an [N, 2] array of (x, y) in metres, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ScanError("positions must be finite")
    return array


def cast_scans(grid: OccupancyGrid, positions: np.ndarray, config: ScanConfig | None = None) -> Scan:
    """Virtual scans at ``positions`` [N, 2] (m, map frame) on ``grid``.

    All rays of a chunk of places march together in steps of ``step_fraction`` cells, a
    block of steps at a time; a ray leaves the march once it has ended, so the cost follows
    the rays' lengths, not the maximum range. A ray's range is the distance of its first
    sample in an occupied cell (or at the start of its unknown run), so it is within one
    cell of the obstacle's near face. Outside the grid is unknown.
    """
    config = config or ScanConfig()
    positions = check_positions(positions)
    ranges = np.empty((len(positions), config.num_rays))
    ends = np.empty((len(positions), config.num_rays), dtype=np.int8)
    for start in range(0, len(positions), _PLACES_PER_CHUNK):
        chunk = slice(start, start + _PLACES_PER_CHUNK)
        ranges[chunk], ends[chunk] = _march(grid, positions[chunk], config)
    return Scan(ranges, ends, config.max_range)


def _march(grid: OccupancyGrid, positions: np.ndarray, config: ScanConfig) -> tuple[np.ndarray, np.ndarray]:
    """Ranges and end codes [N, R] of the rays from ``positions``."""
    step = config.step_fraction * grid.resolution
    num_steps = math.ceil(config.max_range / step)
    run = max(1, math.ceil(config.unknown_depth / step))  # unknown samples in a row that end a ray
    angles = config.angles()
    # Ray origins and directions in cell units, relative to the grid's corner.
    x0 = np.repeat((positions[:, 0] - grid.origin_x) / grid.resolution, len(angles))
    y0 = np.repeat((positions[:, 1] - grid.origin_y) / grid.resolution, len(angles))
    dx = np.tile(np.cos(angles) * step / grid.resolution, len(positions))
    dy = np.tile(np.sin(angles) * step / grid.resolution, len(positions))
    ranges = np.full(len(x0), config.max_range)
    ends = np.full(len(x0), RayEnd.MAX_RANGE, dtype=np.int8)
    cells = grid.data.reshape(-1).view(np.uint8)
    height, width = grid.height, grid.width
    active = np.arange(len(x0))
    first = 0  # step index of the block's first new sample; sample k lies (k + 1) steps out
    while active.size and first < num_steps:
        length = int(np.clip(_BLOCK_SAMPLES // active.size, _MIN_BLOCK_STEPS, _MAX_BLOCK_STEPS))
        # Each block repeats the previous block's last run - 1 samples, so that an unknown
        # run crossing the boundary is seen whole.
        k = np.arange(max(first - run + 1, 0), min(first + length, num_steps))
        col = np.floor(x0[active, None] + dx[active, None] * (k + 1)).astype(np.int64)
        row = np.floor(y0[active, None] + dy[active, None] * (k + 1)).astype(np.int64)
        inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
        flat = np.where(inside, row * width + col, 0)
        code = np.where(inside, _CODES[cells[flat]], RayEnd.UNKNOWN)
        hit_occupied = code == RayEnd.OCCUPIED
        unknown_runs = _run_starts(code == RayEnd.UNKNOWN, run)
        first_occupied = np.where(hit_occupied.any(axis=1), hit_occupied.argmax(axis=1), len(k))
        first_unknown = np.where(unknown_runs.any(axis=1), unknown_runs.argmax(axis=1), len(k))
        end = np.minimum(first_occupied, first_unknown)
        ended = end < len(k)
        rays = active[ended]
        ranges[rays] = np.minimum((k[end[ended]] + 1) * step, config.max_range)
        ends[rays] = np.where(first_occupied[ended] <= first_unknown[ended], RayEnd.OCCUPIED, RayEnd.UNKNOWN)
        active = active[~ended]
        first += length
    return ranges.reshape(len(positions), -1), ends.reshape(len(positions), -1)


def _run_starts(unknown: np.ndarray, run: int) -> np.ndarray:
    """[A, K] bool: the ``run`` samples from here on are all unknown (False where fewer remain)."""
    if run == 1:
        return unknown
    counts = np.concatenate([np.zeros((len(unknown), 1), np.int64), np.cumsum(unknown, axis=1)], axis=1)
    starts = np.zeros_like(unknown)
    starts[:, : unknown.shape[1] - run + 1] = (counts[:, run:] - counts[:, :-run]) == run
    return starts


def resample_laser_scan(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_max: float,
    config: ScanConfig | None = None,
    range_min: float = 0.0,
) -> Scan:
    """A ``sensor_msgs/LaserScan`` (``ranges`` [M], or [N, M] for N scans of one sensor) as
    the classifier's rays.

    Reading j points at ``angle_min + j * angle_increment`` and falls in the sector of the
    ray nearest to it; a ray takes the minimum valid reading of its sector (the nearest
    obstacle, as a cast ray does), capped at ``config.max_range``. Invalid readings (inf,
    NaN, outside [range_min, range_max)) are no returns, as REP 117 has it; a sector with no
    return, e.g. behind a 270-degree laser, is open: max range.
    """
    config = config or ScanConfig()
    readings = np.asarray(ranges, dtype=np.float64)
    if readings.ndim == 1:
        readings = readings[None]
    if readings.ndim != 2 or readings.shape[1] == 0:
        raise ScanError(f"laser ranges must be [M] or [N, M] with M > 0, got shape {np.shape(ranges)}")
    for name, value in (("angle_min", angle_min), ("angle_increment", angle_increment)):
        if not math.isfinite(value):
            raise ScanError(f"laser {name} must be finite, got {value}")
    if angle_increment == 0:
        raise ScanError("laser angle_increment must not be 0")
    if not (math.isfinite(range_max) and range_max > 0 and 0 <= range_min < range_max):
        raise ScanError(f"laser range limits must satisfy 0 <= range_min < range_max, got {range_min}, {range_max}")
    width = 2 * np.pi / config.num_rays
    angles = angle_min + angle_increment * np.arange(readings.shape[1])
    sector = np.floor(angles / width + 0.5).astype(np.int64) % config.num_rays
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(readings) & (readings >= range_min) & (readings < range_max)
    scan_index, reading_index = np.nonzero(valid)
    nearest = np.full((len(readings), config.num_rays), np.inf)
    np.minimum.at(nearest, (scan_index, sector[reading_index]), readings[scan_index, reading_index])
    hit = nearest < config.max_range
    ends = np.where(hit, RayEnd.OCCUPIED, RayEnd.MAX_RANGE).astype(np.int8)
    return Scan(np.where(hit, nearest, config.max_range), ends, config.max_range)
