"""Sequence bags: write -> read round trips in both storages, and damaged or foreign bags."""

from __future__ import annotations

import dataclasses
import math
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from topo_spn.data import bags, mcap_integrity
from topo_spn.data import msg_types as mt
from topo_spn.data.grid import OccupancyGrid
from topo_spn.data.sequence import Room, Sequence
from topo_spn.graph.topo_map import Place, TopoMap, maps_close

STORAGES = ("mcap", "sqlite3")
STORAGE_FILES = {"mcap": ".mcap", "sqlite3": ".db3"}


def make_sequence(name: str = "floor_x") -> Sequence:
    rng = np.random.default_rng(7)
    grid = OccupancyGrid(rng.choice(np.array([-1, 0, 100], np.int8), size=(40, 60)), 0.05, -1.5, -2.0)
    topo_map = TopoMap(("DW", "CR", "1PO"))
    topo_map.add_place(Place(3, 0.1, 0.2, category="CR"))
    topo_map.add_place(Place(5, 1.3, 0.2, category="DW", evidence=np.array([0.2, 0.5, 0.3])))
    topo_map.add_place(Place(9, 1.3, 1.7, placeholder=True))
    topo_map.add_place(Place(11, 7.0, 7.0, category="1PO"))  # a second component
    topo_map.add_edge(3, 5)
    topo_map.add_edge(5, 9, 1.61)
    t = 1_205_846_275.606268 + np.arange(25) * 0.37
    poses = np.column_stack([t, rng.normal(size=25), rng.normal(size=25), rng.uniform(-math.pi, math.pi, 25)])
    rooms = [
        Room("4-CR-1", "CR", np.array([[0.0, 0.0], [2.5, 0.0], [2.5, 1.0], [0.0, 1.0]])),
        Room("4-1PO-2", "1PO", np.array([[6.0, 6.0], [8.0, 6.0], [8.0, 8.5]])),
    ]
    return Sequence(name, grid, poses, topo_map, rooms)


def assert_sequences_equal(got: Sequence, want: Sequence) -> None:
    """Equal up to the precision of the message fields (float32 costs, evidence, outlines)."""
    assert got.name == want.name
    np.testing.assert_array_equal(got.grid.data, want.grid.data)
    assert got.grid.resolution == pytest.approx(want.grid.resolution, rel=1e-7)
    assert (got.grid.origin_x, got.grid.origin_y) == (want.grid.origin_x, want.grid.origin_y)
    np.testing.assert_allclose(got.poses[:, :3], want.poses[:, :3], rtol=0, atol=1e-6)
    yaw_error = np.angle(np.exp(1j * (got.poses[:, 3] - want.poses[:, 3])))
    np.testing.assert_allclose(yaw_error, 0, atol=1e-9)
    assert_topo_maps_equal(got.topo_map, want.topo_map)
    assert [(r.id, r.category) for r in got.rooms] == [(r.id, r.category) for r in want.rooms]
    for g, w in zip(got.rooms, want.rooms):
        np.testing.assert_allclose(g.outline, w.outline, rtol=1e-6)


def assert_topo_maps_equal(got: TopoMap, want: TopoMap) -> None:
    assert maps_close(got, want, atol=1e-6)
    assert got.revision == want.revision


def assert_messages_equal(got: object, want: object, where: str = "msg") -> None:
    """Field-by-field equality of rosbags messages; floats to float32 precision."""
    if dataclasses.is_dataclass(want):
        assert type(got).__name__ == type(want).__name__, where
        for f in dataclasses.fields(want):
            assert_messages_equal(getattr(got, f.name), getattr(want, f.name), f"{where}.{f.name}")
    elif isinstance(want, (list, tuple)):
        assert len(got) == len(want), where  # type: ignore[arg-type]
        for i, (g, w) in enumerate(zip(got, want)):  # type: ignore[call-overload]
            assert_messages_equal(g, w, f"{where}[{i}]")
    elif isinstance(want, np.ndarray):
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-7, err_msg=where)
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-7, abs=1e-12), where
    else:
        assert got == want, where


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One bag per storage of :func:`make_sequence`, shared read-only by the tests."""
    root = tmp_path_factory.mktemp("bags")
    return {s: bags.write_sequence_bag(make_sequence(), root / s, storage=s) for s in STORAGES}


def damaged_copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    return dst


# ---------------------------------------------------------------------- round trips
@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_sequence(written: dict[str, Path], storage: str) -> None:
    path = written[storage]
    assert sorted(p.suffix for p in path.iterdir()) == sorted([".yaml", STORAGE_FILES[storage]])
    assert_sequences_equal(bags.read_sequence_bag(path), make_sequence())


@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_messages(written: dict[str, Path], storage: str) -> None:
    seq = make_sequence()
    typestore = mt.open_typestore()
    t0, t1 = seq.poses[0, 0], seq.poses[-1, 0]
    want = {
        bags.MAP_TOPIC: [mt.grid_to_msg(typestore, seq.grid, t0)],
        bags.POSE_TOPIC: [mt.pose_to_msg(typestore, *row) for row in seq.poses],
        bags.TOPO_MAP_TOPIC: [mt.topo_map_to_bag_msg(typestore, seq.topo_map, t1)],
        bags.ROOMS_TOPIC: [mt.rooms_to_msg(typestore, seq.rooms, t0)],
    }
    got = bags.read_topics(written[storage], typestore, bags.TOPIC_TYPES)
    assert set(got) == set(want)
    for topic in want:
        assert_messages_equal(got[topic], want[topic], topic)


def test_latched_topics_are_transient_local(written: dict[str, Path]) -> None:
    meta = yaml.safe_load((written["mcap"] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    durability = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]["durability"]
        for t in meta["topics_with_message_count"]
    }
    assert durability == {
        "/map": "transient_local",
        "/topo_map": "transient_local",
        "/rooms": "transient_local",
        "/amcl_pose": "volatile",
    }


def test_empty_sequence_round_trips(tmp_path: Path) -> None:
    seq = make_sequence()
    seq.poses = np.zeros((0, 4))
    seq.rooms = []
    got = bags.read_sequence_bag(bags.write_sequence_bag(seq, tmp_path / "empty", storage="sqlite3"))
    assert got.poses.shape == (0, 4) and got.rooms == []
    assert_topo_maps_equal(got.topo_map, seq.topo_map)


def test_write_refuses_existing_path_unless_overwrite(written: dict[str, Path], tmp_path: Path) -> None:
    target = damaged_copy(written["mcap"], tmp_path)
    with pytest.raises(bags.BagError, match="exists already"):
        bags.write_sequence_bag(make_sequence(), target)
    other = make_sequence("replacement")
    bags.write_sequence_bag(other, target, storage="sqlite3", overwrite=True)
    assert bags.read_sequence_bag(target).name == "replacement"
    assert [p.name for p in tmp_path.iterdir()] == [target.name]


def test_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("interrupted")

    monkeypatch.setattr(mt, "topo_map_to_bag_msg", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        bags.write_sequence_bag(make_sequence(), tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"poses": np.zeros((3, 3))}, "poses must be"),
        ({"poses": np.array([[0.0, np.nan, 0.0, 0.0]])}, "non-finite"),
        ({"poses": np.array([[-1.0, 0.0, 0.0, 0.0]])}, "negative timestamps"),
        ({"poses": np.array([[2.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])}, "not in time order"),
    ],
)
def test_write_rejects_bad_poses(tmp_path: Path, change: dict, message: str) -> None:
    seq = dataclasses.replace(make_sequence(), **change)
    with pytest.raises(bags.BagError, match=message):
        bags.write_sequence_bag(seq, tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


def test_write_rejects_ids_a_message_cannot_hold(tmp_path: Path) -> None:
    seq = make_sequence()
    seq.topo_map.add_place(Place(-4, 0.0, 0.0))
    with pytest.raises(bags.BagError, match=r"cannot write bag: place ids \[-4\] do not fit"):
        bags.write_sequence_bag(seq, tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


def test_write_rejects_unknown_storage(tmp_path: Path) -> None:
    with pytest.raises(bags.BagError, match="unknown storage 'rosbag1'"):
        bags.write_sequence_bag(make_sequence(), tmp_path / "bag", storage="rosbag1")


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("keep", [0.5, 0.98])
def test_truncated_bag(written: dict[str, Path], tmp_path: Path, storage: str, keep: float) -> None:
    bag = damaged_copy(written[storage], tmp_path)
    (data_file,) = [p for p in bag.iterdir() if p.suffix == STORAGE_FILES[storage]]
    data = data_file.read_bytes()
    data_file.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(bags.BagError, match="truncated") as info:
        bags.read_sequence_bag(bag)
    assert str(bag) in str(info.value)


@pytest.mark.parametrize("where", [0.3, 0.6, 0.9])
def test_a_flipped_bit_in_an_mcap_bag_is_found_by_its_crcs(written: dict[str, Path], tmp_path: Path, where: float) -> None:
    """Bags written here carry CRCs (the rosbags writer leaves them 0): one flipped bit in
    the data section fails a chunk's or the data section's CRC, naming the file."""
    bag = damaged_copy(written["mcap"], tmp_path)
    (data_file,) = bag.glob("*.mcap")
    mcap_integrity.verify(data_file)  # intact
    data = bytearray(data_file.read_bytes())
    chunks, data_end = mcap_integrity._scan(data, data_file)
    assert all(c.crc for c in chunks) and int.from_bytes(data[data_end + 9 : data_end + 13], "little")
    data[int(data_end * where)] ^= 0x10
    data_file.write_bytes(bytes(data))
    with pytest.raises(bags.BagError, match="fails its CRC") as info:
        bags.read_sequence_bag(bag)
    assert str(data_file) in str(info.value)


def test_rows_missing_from_database(written: dict[str, Path], tmp_path: Path) -> None:
    bag = damaged_copy(written["sqlite3"], tmp_path)
    with sqlite3.connect(bag / "sqlite3.db3") as db:
        db.execute("DELETE FROM messages WHERE id > (SELECT MAX(id) - 5 FROM messages)")
    with pytest.raises(bags.BagError, match=r"truncated bag: topic .* of \d+ messages"):
        bags.read_sequence_bag(bag)


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(bags.BagError, match="no such bag"):
        bags.read_sequence_bag(tmp_path / "nothing")
    (tmp_path / "file.mcap").write_bytes(b"\x89MCAP0\r\n")
    with pytest.raises(bags.BagError, match="expected a directory"):
        bags.read_sequence_bag(tmp_path / "file.mcap")
    (tmp_path / "dir").mkdir()
    with pytest.raises(bags.BagError, match="metadata.yaml is missing"):
        bags.read_sequence_bag(tmp_path / "dir")


@pytest.mark.parametrize("text", ["{not yaml: [", "rosbag2_bagfile_information: {version: 9}"])
def test_unreadable_metadata(written: dict[str, Path], tmp_path: Path, text: str) -> None:
    bag = damaged_copy(written["mcap"], tmp_path)
    (bag / "metadata.yaml").write_text(text)
    with pytest.raises(bags.BagError, match=str(bag)):
        bags.read_sequence_bag(bag)


def _write_raw_bag(path: Path, topics: dict[str, tuple[str, Any]], typestore: Typestore) -> None:
    """A bag with one message per topic: {topic: (type, message)}."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, (msgtype, msg) in topics.items():
            conn = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(conn, 1, typestore.serialize_cdr(msg, msgtype))


def _messages(typestore: Typestore) -> dict[str, tuple[str, Any]]:
    """The three required topics, one valid message each."""
    seq = make_sequence()
    return {
        bags.MAP_TOPIC: (mt.OCCUPANCY_GRID, mt.grid_to_msg(typestore, seq.grid)),
        bags.POSE_TOPIC: (mt.POSE_WITH_COVARIANCE_STAMPED, mt.pose_to_msg(typestore, 1.0, 0.0, 0.0, 0.0)),
        bags.TOPO_MAP_TOPIC: (mt.TOPOLOGICAL_MAP, mt.topo_map_to_bag_msg(typestore, seq.topo_map)),
    }


def test_missing_topic(tmp_path: Path) -> None:
    typestore = mt.open_typestore()
    topics = _messages(typestore)
    del topics[bags.TOPO_MAP_TOPIC]
    _write_raw_bag(tmp_path / "bag", topics, typestore)
    with pytest.raises(bags.BagError, match="missing required topic /topo_map"):
        bags.read_sequence_bag(tmp_path / "bag")


def test_rooms_topic_is_optional(tmp_path: Path) -> None:
    typestore = mt.open_typestore()
    _write_raw_bag(tmp_path / "bag", _messages(typestore), typestore)
    seq = bags.read_sequence_bag(tmp_path / "bag")
    assert seq.rooms == [] and seq.poses.shape == (1, 4) and seq.name == "bag"


def test_foreign_message_type(tmp_path: Path) -> None:
    typestore = mt.open_typestore()
    topics = _messages(typestore)
    topics[bags.TOPO_MAP_TOPIC] = ("std_msgs/msg/String", typestore.types["std_msgs/msg/String"](data="x"))
    _write_raw_bag(tmp_path / "bag", topics, typestore)
    with pytest.raises(bags.BagError, match="topic /topo_map has message type std_msgs/msg/String"):
        bags.read_sequence_bag(tmp_path / "bag")


def test_foreign_message_definition(tmp_path: Path) -> None:
    """Same type name, other fields (e.g. an old version of topo_spn_msgs): refused by hash."""
    ours = mt.open_typestore()
    theirs = get_typestore(Stores.ROS2_JAZZY)
    theirs.register(get_types_from_msg("std_msgs/Header header\nstring[] places", mt.TOPOLOGICAL_MAP))
    topics = _messages(ours)
    topics[bags.TOPO_MAP_TOPIC] = (
        mt.TOPOLOGICAL_MAP,
        theirs.types[mt.TOPOLOGICAL_MAP](header=mt.header(ours, 0.0), places=["a"]),
    )
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, (msgtype, msg) in topics.items():
            store = theirs if topic == bags.TOPO_MAP_TOPIC else ours
            conn = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conn, 1, store.serialize_cdr(msg, msgtype))
    with pytest.raises(bags.BagError, match="different definition of topo_spn_msgs/msg/TopologicalMap"):
        bags.read_sequence_bag(tmp_path / "bag")


def test_inconsistent_topo_map_message(tmp_path: Path) -> None:
    typestore = mt.open_typestore()
    topics = _messages(typestore)
    msg = topics[bags.TOPO_MAP_TOPIC][1]
    msg.edge_a, msg.edge_b = np.append(msg.edge_a, np.uint32(3)), np.append(msg.edge_b, np.uint32(404))
    msg.edge_cost = np.append(msg.edge_cost, np.float32(1.0))
    _write_raw_bag(tmp_path / "bag", topics, typestore)
    with pytest.raises(bags.BagError, match="invalid message content: edge 3-404 names unknown place 404"):
        bags.read_sequence_bag(tmp_path / "bag")
