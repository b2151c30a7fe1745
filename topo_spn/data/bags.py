"""Sequences as rosbag2 bags (docs/design.md §7), read and written with ``rosbags`` (no ROS needed).

A sequence bag holds:

``/map``        nav_msgs/msg/OccupancyGrid, one message at the first pose's time (latched)
``/amcl_pose``  geometry_msgs/msg/PoseWithCovarianceStamped, one per pose
``/topo_map``   topo_spn_msgs/msg/TopologicalMap, raw labels, at the last pose's time (latched);
                a reader takes the last message
``/rooms``      topo_spn_msgs/msg/RoomAnnotations, one message at the first pose's time (latched)

``/rooms`` is optional on reading (a sequence without annotations has no rooms); the other
three are required. The sequence name is kept in the bag's custom metadata (falling back to
the bag directory's name). Writes are atomic: the bag is built in a staging directory
beside the target and renamed into place once complete, so a crash never leaves a
half-written bag under the target name.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer, WriterError

from topo_spn.data import mcap_integrity
from topo_spn.data.atomic_dir import recover_interrupted, replace_directory
from topo_spn.data.errors import DataError
from topo_spn.data import msg_types as mt
from topo_spn.data.sequence import Sequence

MAP_TOPIC = "/map"
POSE_TOPIC = "/amcl_pose"
TOPO_MAP_TOPIC = "/topo_map"
ROOMS_TOPIC = "/rooms"

# topic -> message type, in the order the topics are written.
TOPIC_TYPES: dict[str, str] = {
    MAP_TOPIC: mt.OCCUPANCY_GRID,
    POSE_TOPIC: mt.POSE_WITH_COVARIANCE_STAMPED,
    TOPO_MAP_TOPIC: mt.TOPOLOGICAL_MAP,
    ROOMS_TOPIC: mt.ROOM_ANNOTATIONS,
}
REQUIRED_TOPICS: tuple[str, ...] = (MAP_TOPIC, POSE_TOPIC, TOPO_MAP_TOPIC)
LATCHED_TOPICS: frozenset[str] = frozenset({MAP_TOPIC, TOPO_MAP_TOPIC, ROOMS_TOPIC})

STORAGES: dict[str, StoragePlugin] = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
SEQUENCE_NAME_KEY = "topo_spn.sequence_name"

_NO_TIME = QosTime(sec=0, nsec=0)
_LATCHED_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=_NO_TIME,
    lifespan=_NO_TIME,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=_NO_TIME,
    avoid_ros_namespace_conventions=False,
)
_STREAM_QOS = _LATCHED_QOS._replace(depth=10, durability=QosDurability.VOLATILE)


class BagError(DataError, ValueError):
    """A bag cannot be written, or is not a readable sequence bag; the message names the path."""


# ---------------------------------------------------------------------- writing
def write_sequence_bag(seq: Sequence, path: Path | str, storage: str = "mcap", overwrite: bool = False) -> Path:
    """Write ``seq`` as a rosbag2 directory at ``path`` (``storage``: "mcap" or "sqlite3").

    Refuses an existing ``path`` unless ``overwrite``. Returns the bag path.
    """
    path = Path(path)
    if storage not in STORAGES:
        raise BagError(f"{path}: unknown storage {storage!r}; use one of {sorted(STORAGES)}")
    if path.exists() and not overwrite:
        raise BagError(f"{path}: exists already (pass overwrite=True to replace it)")
    poses = np.asarray(seq.poses, dtype=np.float64)
    if poses.size == 0:
        poses = poses.reshape(0, 4)
    if poses.ndim != 2 or poses.shape[1] != 4:
        raise BagError(f"{path}: sequence {seq.name!r} poses must be [T, 4] (t, x, y, yaw), got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise BagError(f"{path}: sequence {seq.name!r} has non-finite poses")
    if np.any(poses[:, 0] < 0):
        raise BagError(f"{path}: sequence {seq.name!r} has negative timestamps (bags need t >= 0)")
    if np.any(np.diff(poses[:, 0]) < 0):
        raise BagError(f"{path}: sequence {seq.name!r} poses are not in time order (a bag keeps time order only)")
    t_first = float(poses[0, 0]) if len(poses) else 0.0
    t_last = float(poses[-1, 0]) if len(poses) else 0.0

    try:
        staged = StagedBag(path)
    except OSError as exc:
        raise BagError(f"{path}: cannot write bag: {exc}") from exc
    try:
        _write_bag(seq, poses, t_first, t_last, staged.target, STORAGES[storage])
        staged.commit()
    except (WriterError, OSError, ValueError) as exc:  # ValueError: content a message cannot hold
        raise BagError(f"{path}: cannot write bag: {exc}") from exc
    finally:
        staged.discard()
    return path


class StagedBag:
    """A bag directory built at :attr:`target`, in a staging folder beside ``path``, and
    moved to ``path`` by :meth:`commit`, replacing a bag already there in one step
    (:mod:`topo_spn.data.atomic_dir`): a crash or an error never leaves a half-written bag
    under the final name, nor the name without a bag. What killed writers left (staging
    folders ``.NAME.PID.XXXX.tmp``) is cleaned up, or put back, when the next one starts."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        recover_interrupted(self.path)
        self._staging = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.{os.getpid()}.", suffix=".tmp", dir=self.path.parent))
        self.target = self._staging / self.path.name

    def commit(self) -> None:
        for storage_file in self.target.glob("*.mcap"):
            mcap_integrity.seal(storage_file)  # CRCs, so that a damaged copy is found when read
        replace_directory(self.target, self.path, self._staging)  # the old bag ends in staging
        self.discard()

    def discard(self) -> None:
        shutil.rmtree(self._staging, ignore_errors=True)


def _write_bag(
    seq: Sequence, poses: np.ndarray, t_first: float, t_last: float, path: Path, plugin: StoragePlugin
) -> None:
    typestore = mt.open_typestore()
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        writer.set_custom_data(SEQUENCE_NAME_KEY, seq.name)
        connections = {
            topic: writer.add_connection(
                topic,
                msgtype,
                typestore=typestore,
                offered_qos_profiles=[_LATCHED_QOS if topic in LATCHED_TOPICS else _STREAM_QOS],
            )
            for topic, msgtype in TOPIC_TYPES.items()
        }

        def put(topic: str, msg: Any) -> None:
            data = typestore.serialize_cdr(msg, TOPIC_TYPES[topic])
            writer.write(connections[topic], mt.stamp_to_nanoseconds(msg.header.stamp), data)

        put(MAP_TOPIC, mt.grid_to_msg(typestore, seq.grid, t_first))
        put(ROOMS_TOPIC, mt.rooms_to_msg(typestore, seq.rooms, t_first))
        for t, x, y, yaw in poses:
            put(POSE_TOPIC, mt.pose_to_msg(typestore, t, x, y, yaw))
        put(TOPO_MAP_TOPIC, mt.topo_map_to_bag_msg(typestore, seq.topo_map, t_last))


# ---------------------------------------------------------------------- reading
def read_sequence_bag(path: Path | str) -> Sequence:
    """Read a sequence bag written by :func:`write_sequence_bag` (or recorded with the same topics).

    Raises :class:`BagError` naming the path and the problem: not a bag directory, unreadable
    metadata, truncated or corrupt storage, a missing required topic or message, or a topic
    with a foreign message type or definition.
    """
    path = Path(path)
    typestore = mt.open_typestore()
    timed, custom = _read_bag(path, typestore, TOPIC_TYPES)
    messages = {topic: [m for _, m in pairs] for topic, pairs in timed.items()}
    for topic in REQUIRED_TOPICS:
        if topic not in messages:
            raise BagError(f"{path}: missing required topic {topic}")
    for topic in (MAP_TOPIC, TOPO_MAP_TOPIC):
        if not messages[topic]:
            raise BagError(f"{path}: topic {topic} has no messages")
    try:
        grid = mt.grid_from_msg(messages[MAP_TOPIC][-1])
        topo_map = mt.topo_map_from_msg(messages[TOPO_MAP_TOPIC][-1])
        rooms = mt.rooms_from_msg(messages[ROOMS_TOPIC][-1]) if messages.get(ROOMS_TOPIC) else []
    except ValueError as exc:  # GridError, TopoMapError and the converters' own checks
        raise BagError(f"{path}: invalid message content: {exc}") from exc
    poses = np.array([mt.pose_from_msg(m) for m in messages[POSE_TOPIC]], dtype=np.float64).reshape(-1, 4)
    name = custom.get(SEQUENCE_NAME_KEY) or path.name
    return Sequence(name=name, grid=grid, poses=poses, topo_map=topo_map, rooms=rooms)


def read_topics(path: Path | str, typestore: Any, topic_types: dict[str, str]) -> dict[str, list[Any]]:
    """Deserialized messages of the bag's ``topic_types`` topics, in bag order.

    Topics absent from the bag are absent from the result. A topic whose type or type
    definition differs from ``topic_types``/``typestore`` is a :class:`BagError`.
    """
    return {topic: [m for _, m in timed] for topic, timed in _read_bag(Path(path), typestore, topic_types)[0].items()}


def read_timed_topics(path: Path | str, typestore: Any, topic_types: dict[str, str]) -> dict[str, list[tuple[int, Any]]]:
    """Like :func:`read_topics`, with each message's bag timestamp (ns): for a recorded
    bag, when the recorder received it."""
    return _read_bag(Path(path), typestore, topic_types)[0]


def _read_bag(
    path: Path, typestore: Any, topic_types: dict[str, str]
) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, str]]:
    """((timestamp ns, message) pairs per topic, the bag's custom metadata)."""
    check_bag(path)
    try:
        with Reader(path) as reader:
            custom = dict(reader.storage.metadata.custom or {})  # type: ignore[attr-defined]
            wanted = [c for c in reader.connections if c.topic in topic_types]
            for conn in wanted:
                _check_connection(path, conn, typestore, topic_types[conn.topic])
            messages: dict[str, list[tuple[int, Any]]] = {conn.topic: [] for conn in wanted}
            for conn, timestamp, raw in reader.messages(connections=wanted):
                messages[conn.topic].append((timestamp, typestore.deserialize_cdr(raw, conn.msgtype)))
    except BagError:
        raise
    # Only rosbags runs in this block, and damaged bytes make it raise almost anything
    # (measured with random corruption: ReaderError, SerdeError, apsw.CorruptError,
    # UnicodeDecodeError, OverflowError, KeyError, MemoryError), so all of it means "corrupt".
    except Exception as exc:
        raise BagError(f"{path}: corrupt or truncated bag: {type(exc).__name__}: {exc}") from exc
    listed: dict[str, int] = {}
    for conn in wanted:
        listed[conn.topic] = listed.get(conn.topic, 0) + conn.msgcount
    for topic, count in listed.items():
        if len(messages[topic]) < count:
            raise BagError(
                f"{path}: truncated bag: topic {topic} has {len(messages[topic])} of "
                f"{count} messages listed in metadata.yaml"
            )
    return messages, custom


def _check_bag_dir(path: Path) -> None:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if not path.is_dir():
        raise BagError(f"{path}: not a rosbag2 bag (expected a directory with metadata.yaml)")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: not a rosbag2 bag (metadata.yaml is missing)")


def check_bag(path: Path | str) -> None:
    """Raise :class:`BagError` unless ``path`` is a bag directory whose MCAP files pass every
    CRC they carry (:mod:`topo_spn.data.mcap_integrity`); read before any message is."""
    path = Path(path)
    _check_bag_dir(path)
    for storage_file in sorted(path.glob("*.mcap")):
        try:
            mcap_integrity.verify(storage_file)
        except (mcap_integrity.McapIntegrityError, OSError) as exc:
            raise BagError(str(exc)) from exc


def _check_connection(path: Path, conn: Any, typestore: Any, expected_type: str) -> None:
    if conn.msgtype != expected_type:
        raise BagError(f"{path}: topic {conn.topic} has message type {conn.msgtype}, expected {expected_type}")
    if conn.digest and conn.digest != typestore.hash_rihs01(expected_type):
        raise BagError(
            f"{path}: topic {conn.topic} uses a different definition of {expected_type} "
            f"(type hash {conn.digest}) than this package's message files"
        )
