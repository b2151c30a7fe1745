"""ROS message types without ROS: a rosbags typestore and model <-> message conversions.

Offline tools (bag import/export, training) must work without compiled interfaces, so the
project's own messages are registered into a rosbags typestore straight from the ``.msg``
files in ``msg_defs/topo_spn_msgs/msg``. The conversions below build rosbags message
dataclasses from the model types (:class:`TopoMap`, :class:`OccupancyGrid`, :class:`Room`)
and read them back. The readers only use attribute access, so they also accept rclpy
messages of the same types.

Several message fields are float32 (edge costs, evidence, grid resolution); values come
back as the float64 nearest to the stored float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from topo_spn.config_files import REPO_ROOT, install_prefixes
from topo_spn.data.errors import DataError
from topo_spn.data.grid import OccupancyGrid, grid_from_row_major
from topo_spn.data.sequence import Room
from topo_spn.graph.topo_map import MapArrays, TopoMap, TopoMapError

MSG_PACKAGE = "topo_spn_msgs"
# Registration order: a type's dependencies come before it.
MSG_NAMES: tuple[str, ...] = ("TopologicalMap", "Room", "RoomAnnotations", "SemanticMap")

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
POSE_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TOPOLOGICAL_MAP = f"{MSG_PACKAGE}/msg/TopologicalMap"
ROOM_ANNOTATIONS = f"{MSG_PACKAGE}/msg/RoomAnnotations"

MAP_FRAME = "map"


class MsgTypesError(DataError, RuntimeError):
    """The project's message definitions cannot be found or parsed (a broken install)."""


def msg_dir_candidates() -> list[Path]:
    """Where ``topo_spn_msgs/msg/*.msg`` may be, in order of preference.

    A repository checkout or editable install has ``msg_defs/`` beside the package; an
    installed package has the files under ``<prefix>/share/topo_spn_msgs/msg`` (this
    interpreter's prefix, then each AMENT_PREFIX_PATH entry, as a sourced ROS install has).
    """
    return [REPO_ROOT / "msg_defs" / MSG_PACKAGE / "msg"] + [p / "share" / MSG_PACKAGE / "msg" for p in install_prefixes()]


def find_msg_dir() -> Path:
    candidates = msg_dir_candidates()
    for candidate in candidates:
        if all((candidate / f"{name}.msg").is_file() for name in MSG_NAMES):
            return candidate
    raise MsgTypesError(
        f"cannot find the {MSG_PACKAGE} message definitions ({', '.join(MSG_NAMES)}.msg); looked in "
        + ", ".join(str(c) for c in candidates)
    )


def open_typestore() -> Typestore:
    """A fresh ROS 2 Jazzy typestore with the topo_spn_msgs types registered."""
    msg_dir = find_msg_dir()
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for name in MSG_NAMES:
        path = msg_dir / f"{name}.msg"
        try:
            typestore.register(get_types_from_msg(path.read_text(), f"{MSG_PACKAGE}/msg/{name}"))
        except Exception as exc:  # rosbags raises several parser/typesys error types
            raise MsgTypesError(f"{path}: cannot register message type: {exc}") from exc
    return typestore


# ---------------------------------------------------------------------- time and headers
def stamp(typestore: Typestore, t: float) -> Any:
    """builtin_interfaces/Time of ``t`` seconds (nanosecond resolution)."""
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return typestore.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nanosec)


def stamp_to_seconds(time_msg: Any) -> float:
    return float(time_msg.sec) + float(time_msg.nanosec) * 1e-9


def stamp_to_nanoseconds(time_msg: Any) -> int:
    """Bag timestamp (int ns) of a header stamp."""
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def header(typestore: Typestore, t: float, frame_id: str = MAP_FRAME) -> Any:
    return typestore.types["std_msgs/msg/Header"](stamp=stamp(typestore, t), frame_id=frame_id)


def _pose(typestore: Typestore, x: float, y: float, yaw: float) -> Any:
    types = typestore.types
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )


def _yaw(orientation: Any) -> float:
    """Yaw of a quaternion (rotation about z; roll and pitch are ignored)."""
    q = orientation
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# ---------------------------------------------------------------------- occupancy grid
def grid_to_msg(typestore: Typestore, grid: OccupancyGrid, t: float = 0.0) -> Any:
    types = typestore.types
    info = types["nav_msgs/msg/MapMetaData"](
        map_load_time=stamp(typestore, t),
        resolution=float(grid.resolution),
        width=grid.width,
        height=grid.height,
        origin=_pose(typestore, grid.origin_x, grid.origin_y, 0.0),
    )
    return types[OCCUPANCY_GRID](
        header=header(typestore, t),
        info=info,
        data=np.ascontiguousarray(grid.data, dtype=np.int8).reshape(-1),
    )


def grid_from_msg(msg: Any) -> OccupancyGrid:
    """Grid of a nav_msgs/OccupancyGrid with its raw values (a bag reads back as written;
    see :func:`topo_spn.data.grid.grid_from_row_major` for the threshold rule users apply).

    The origin's rotation is not supported by :class:`OccupancyGrid` and must be zero.
    """
    info = msg.info
    if abs(_yaw(info.origin.orientation)) > 1e-9:
        raise ValueError("occupancy grids with a rotated origin are not supported")
    origin = info.origin.position
    return grid_from_row_major(msg.data, info.width, info.height, info.resolution, origin.x, origin.y, thresholded=False)


# ---------------------------------------------------------------------- poses
def pose_to_msg(typestore: Typestore, t: float, x: float, y: float, yaw: float) -> Any:
    """A geometry_msgs/PoseWithCovarianceStamped; ground-truth poses have zero covariance."""
    types = typestore.types
    return types[POSE_WITH_COVARIANCE_STAMPED](
        header=header(typestore, t),
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=_pose(typestore, x, y, yaw), covariance=np.zeros(36, dtype=np.float64)
        ),
    )


def pose_from_msg(msg: Any) -> tuple[float, float, float, float]:
    """(t, x, y, yaw) of a PoseWithCovarianceStamped."""
    pose = msg.pose.pose
    return (stamp_to_seconds(msg.header.stamp), float(pose.position.x), float(pose.position.y), _yaw(pose.orientation))


# ---------------------------------------------------------------------- topological map
def topo_map_fields(topo_map: TopoMap) -> dict[str, Any]:
    """The array fields of a TopologicalMap message for a map (numpy arrays of the
    message's element types, one entry per place or edge; see the .msg file); place ids
    must fit the message's uint32."""
    arrays = topo_map.arrays()
    if arrays.ids.size and not (0 <= arrays.ids.min() and arrays.ids.max() < 2**32):
        bad = arrays.ids[(arrays.ids < 0) | (arrays.ids >= 2**32)]
        raise ValueError(f"place ids {bad[:5].tolist()} do not fit a uint32 message field")
    with_evidence = bool(arrays.has_evidence.any())
    return {
        "revision": int(topo_map.revision),
        "categories": list(topo_map.categories),
        "place_ids": arrays.ids.astype(np.uint32),
        "place_x": arrays.positions[:, 0].astype(np.float64),
        "place_y": arrays.positions[:, 1].astype(np.float64),
        "place_placeholder": arrays.placeholder.astype(np.uint8),
        "place_category": arrays.category_index.astype(np.int32),
        "place_has_evidence": arrays.has_evidence.astype(np.uint8) if with_evidence else np.zeros(0, np.uint8),
        "place_evidence": arrays.evidence.astype(np.float32).ravel() if with_evidence else np.zeros(0, np.float32),
        "edge_a": arrays.ids[arrays.edges[:, 0]].astype(np.uint32),
        "edge_b": arrays.ids[arrays.edges[:, 1]].astype(np.uint32),
        "edge_cost": arrays.costs.astype(np.float32),
    }


def topo_map_to_bag_msg(typestore: Typestore, topo_map: TopoMap, t: float = 0.0) -> Any:
    """TopologicalMap message of a map (rosbags)."""
    return typestore.types[TOPOLOGICAL_MAP](header=header(typestore, t), **topo_map_fields(topo_map))


def topo_map_from_msg(msg: Any) -> TopoMap:
    """TopoMap of a TopologicalMap message; its revision is the message's.

    Raises :class:`~topo_spn.graph.topo_map.TopoMapError` for an inconsistent message
    (arrays of different lengths, unknown edge ends, bad values: the first problem found).
    """
    categories = tuple(msg.categories)
    ids = np.asarray(msg.place_ids, dtype=np.int64)
    n, c = ids.size, len(categories)
    for name in ("place_x", "place_y", "place_placeholder", "place_category"):
        if len(getattr(msg, name)) != n:
            raise TopoMapError(f"{name} has {len(getattr(msg, name))} entries for {n} places")
    has_evidence = np.asarray(msg.place_has_evidence, dtype=bool)
    evidence = np.asarray(msg.place_evidence, dtype=np.float64)
    if has_evidence.size == 0 and evidence.size == 0:
        has_evidence, evidence = np.zeros(n, dtype=bool), np.ones((n, c))
    elif has_evidence.size != n or evidence.size != n * c:
        raise TopoMapError(
            f"place_has_evidence has {has_evidence.size} entries and place_evidence {evidence.size} values"
            f" for {n} places x {c} categories (both empty when no place has evidence)"
        )
    if not len(msg.edge_a) == len(msg.edge_b) == len(msg.edge_cost):
        raise TopoMapError(f"edge_a, edge_b and edge_cost have {len(msg.edge_a)}, {len(msg.edge_b)} and {len(msg.edge_cost)} entries")
    edge_ids = np.stack([np.asarray(msg.edge_a, dtype=np.int64), np.asarray(msg.edge_b, dtype=np.int64)], axis=1).reshape(-1, 2)
    arrays = MapArrays(
        ids=ids,
        positions=np.stack([np.asarray(msg.place_x, dtype=np.float64), np.asarray(msg.place_y, dtype=np.float64)], axis=1),
        placeholder=np.asarray(msg.place_placeholder, dtype=bool),
        category_index=np.asarray(msg.place_category, dtype=np.int64),
        evidence=evidence.reshape(n, c),
        has_evidence=has_evidence,
        edges=np.zeros((0, 2), dtype=np.int64),
        costs=np.asarray(msg.edge_cost, dtype=np.float64),
    )
    return TopoMap.from_arrays(categories, arrays, edge_ids, revision=int(msg.revision))


@dataclass(frozen=True)
class SemanticMapArrays:
    """A SemanticMap's per-place content: ``place_ids`` [N], ``probabilities`` [N, C] over
    ``categories``, ``most_likely`` [N] the MPE category names (None: none) and
    ``place_novelty`` [N]."""

    place_ids: np.ndarray
    categories: tuple[str, ...]
    probabilities: np.ndarray
    most_likely: list[str | None]
    place_novelty: np.ndarray

    def most_likely_by_id(self) -> dict[int, str | None]:
        return dict(zip(self.place_ids.tolist(), self.most_likely))

    def most_probable_by_id(self) -> dict[int, str]:
        """Each place's category of highest marginal probability (what the marginals say,
        beside the MPE's joint completion in ``most_likely``)."""
        best = self.probabilities.argmax(axis=1)
        return {pid: self.categories[c] for pid, c in zip(self.place_ids.tolist(), best.tolist())}


def semantic_map_from_msg(msg: Any) -> SemanticMapArrays:
    """The arrays of a SemanticMap message; ``ValueError`` if their lengths disagree."""
    categories = tuple(msg.categories)
    ids = np.asarray(msg.place_ids, dtype=np.int64)
    n, c = ids.size, len(categories)
    probabilities = np.asarray(msg.probabilities, dtype=np.float64)
    if probabilities.size != n * c or len(msg.most_likely) != n or len(msg.place_novelty) != n:
        raise ValueError(
            f"SemanticMap with {n} places and {c} categories has {probabilities.size} probabilities, "
            f"{len(msg.most_likely)} most_likely and {len(msg.place_novelty)} place_novelty entries"
        )
    most_likely = [categories[i] if 0 <= i < c else None for i in np.asarray(msg.most_likely, dtype=np.int64).tolist()]
    return SemanticMapArrays(ids, categories, probabilities.reshape(n, c), most_likely, np.asarray(msg.place_novelty, dtype=np.float64))


# ---------------------------------------------------------------------- rooms
def rooms_to_msg(typestore: Typestore, rooms: list[Room], t: float = 0.0) -> Any:
    types = typestore.types
    point32, polygon, room_type = (
        types["geometry_msgs/msg/Point32"],
        types["geometry_msgs/msg/Polygon"],
        types[f"{MSG_PACKAGE}/msg/Room"],
    )
    return types[ROOM_ANNOTATIONS](
        header=header(typestore, t),
        rooms=[
            room_type(
                id=r.id,
                category=r.category,
                outline=polygon(points=[point32(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(r.outline)]),
            )
            for r in rooms
        ],
    )


def rooms_from_msg(msg: Any) -> list[Room]:
    """Rooms of a RoomAnnotations message (outline vertices are float32 in the message)."""
    return [
        Room(
            id=r.id,
            category=r.category,
            outline=np.array([(p.x, p.y) for p in r.outline.points], dtype=np.float64).reshape(-1, 2),
        )
        for r in msg.rooms
    ]
