"""`topo-spn replay` and `topo-spn record` in separate processes: a bag replayed over DDS and
recorded again reads back as the same sequence; a corrupt bag or missing topic is refused.
In process: the recorder keeps its bag only when its block ends normally."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from fixtures.example_map import example_map
from processes import process_group, run_python
from ros_client import Client
from rosbags.rosbag2 import Reader
from std_msgs.msg import String

from topo_spn.data.bags import read_sequence_bag, write_sequence_bag
from topo_spn.data.grid import OccupancyGrid
from topo_spn.data.sequence import Room, Sequence
from topo_spn.graph.topo_map import maps_close
from topo_spn.ros.qos import LATCHED
from topo_spn.ros.record import BagRecorder

TOPICS = ["/map", "/amcl_pose", "/topo_map", "/rooms"]


def _small_sequence() -> Sequence:
    grid = np.zeros((40, 60), dtype=np.int8)
    grid[0, :] = grid[-1, :] = 100
    t = np.arange(20) * 0.1
    poses = np.stack([t, 0.5 + 0.1 * np.arange(20), np.full(20, 1.0), np.zeros(20)], axis=1)
    room = Room("1-CR-1", "CR", np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]]))
    return Sequence("small", OccupancyGrid(grid, 0.05, -0.5, -0.5), poses, example_map(), [room])


def _wait_for_exit(child, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if child.poll() is not None:
            return
        time.sleep(0.05)
    raise AssertionError(f"process did not finish within {timeout} s")


def test_replayed_bag_records_back_to_the_same_sequence(ros_env, tmp_path):
    source = write_sequence_bag(_small_sequence(), tmp_path / "source", storage="sqlite3")
    recorded = tmp_path / "recorded"
    with process_group(ros_env) as group:
        replay = group.start_python(
            "-m", "topo_spn.cli", "replay", str(source), "--rate", "4", "--wait-for-subscribers", "15", "--hold", "3"
        )
        record = group.start_python("-m", "topo_spn.cli", "record", str(recorded), "--topics", *TOPICS)
        _wait_for_exit(replay, timeout=40)
        assert replay.returncode == 0, replay.communicate()[1]
        time.sleep(0.5)  # let the last stream messages land
        os.killpg(record.pid, signal.SIGINT)
        out, err = record.communicate(timeout=20)
        assert record.returncode == 0, err
    back, original = read_sequence_bag(recorded), _small_sequence()
    assert maps_close(back.topo_map, original.topo_map)
    assert np.array_equal(back.grid.data, original.grid.data)
    assert back.grid.resolution == pytest.approx(0.05)
    np.testing.assert_allclose(back.poses, original.poses, atol=1e-6)
    assert [r.id for r in back.rooms] == ["1-CR-1"]
    assert "20 on /amcl_pose" in out


def test_replay_and_train_refuse_a_missing_topic_a_flipped_bit_and_a_truncated_bag(ros_env, tmp_path):
    source = write_sequence_bag(_small_sequence(), tmp_path / "source", storage="mcap")
    result = run_python(ros_env, "-m", "topo_spn.cli", "replay", str(source), "--topics", "/nope", "--hold", "0")
    assert result.returncode == 1 and "no such topic(s) in bag: /nope" in result.stderr
    (data_file,) = source.glob("*.mcap")
    intact = data_file.read_bytes()
    flipped = bytearray(intact)
    flipped[len(flipped) // 3] ^= 0x01  # one bit
    data_file.write_bytes(bytes(flipped))
    for command in (["replay", str(source), "--hold", "0"], ["train", str(source), "--out", str(tmp_path / "m.tspn")]):
        result = run_python(ros_env, "-m", "topo_spn.cli", *command)
        assert result.returncode == 1 and f"{data_file}: chunk" in result.stderr and "fails its CRC" in result.stderr, result.stderr
    assert not (tmp_path / "m.tspn").exists()
    result = run_python(ros_env, "-m", "topo_spn.cli", "replay", str(source), "--hold", "0", "--skip-corrupt")
    assert result.returncode == 0 and "warning" in result.stderr and "fails its CRC" in result.stderr, result.stderr
    assert "replayed" in result.stdout
    data_file.write_bytes(intact[:200])
    result = run_python(ros_env, "-m", "topo_spn.cli", "replay", str(source), "--hold", "0")
    assert result.returncode == 1 and str(source) in result.stderr


def test_a_recording_is_kept_when_its_block_ends_normally_and_discarded_on_an_exception(ros_env, tmp_path):
    client = Client()
    try:
        client.node.create_publisher(String, "/chatter", LATCHED).publish(String(data="hello"))
        with BagRecorder(client.node, tmp_path / "kept", ["/chatter"]) as recorder:
            client.spin_until(lambda: recorder.stats.messages["/chatter"] == 1, 20, "the recorded message")
        with pytest.raises(RuntimeError, match="recording failed"), BagRecorder(client.node, tmp_path / "failed", ["/chatter"]):
            raise RuntimeError("recording failed")
    finally:
        client.close()
    assert [path.name for path in tmp_path.iterdir()] == ["kept"]  # no bag, nor staging folder, of the failed one
    with Reader(tmp_path / "kept") as reader:
        assert reader.message_count == 1
