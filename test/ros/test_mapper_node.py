"""The topo_mapper node in its own process, fed by `topo-spn replay` of a synthetic floor."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from processes import process_group, run_python
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_client import Client, grid_msg, latest_stat, mapper_topics, pose_msg
from topo_spn_msgs.msg import TopologicalMap

from topo_spn.classifier import ClassifierConfig, PlaceClassifier, place_samples, save_place_classifier
from topo_spn.data.bags import write_sequence_bag
from topo_spn.data.synth import generate_floor, generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.ros.conversions import msg_to_topo_map
from topo_spn.ros.qos import LATCHED, STREAM

CONFIG = "config/topo_mapper.yaml"


TOUR_POSES = 800  # the first 80 s of the tour: corridors and a few rooms


@pytest.fixture(scope="module")
def floor_bag(tmp_path_factory):
    floor = generate_floor(5)
    floor.poses = floor.poses[:TOUR_POSES]
    return floor, write_sequence_bag(floor, tmp_path_factory.mktemp("floor") / "floor_005")


def _spin_until_quiet(client: Client, maps: list, quiet_s: float, timeout: float) -> None:
    """Spin until no new map arrived for ``quiet_s`` (the mapper has caught up)."""
    deadline, count, last_change = time.monotonic() + timeout, len(maps), time.monotonic()
    while time.monotonic() - last_change < quiet_s and time.monotonic() < deadline:
        client.executor.spin_once(timeout_sec=0.05)
        if len(maps) != count:
            count, last_change = len(maps), time.monotonic()


def test_replayed_floor_is_mapped_into_places_and_placeholders(ros_env, floor_bag):
    floor, bag = floor_bag
    with process_group(ros_env) as group:
        mapper = group.start_python(
            "-m", "topo_spn.ros.mapper_node", "--ros-args", "--params-file", CONFIG, "-p", "label_visited_from_rooms:=true",
        )
        client = Client()
        try:
            maps = client.collect(TopologicalMap, "/topo_map", LATCHED)
            replay = run_python(
                ros_env, "-m", "topo_spn.cli", "replay", str(bag), "--rate", "8",
                "--topics", "/map", "/amcl_pose", "/rooms", "--wait-for-subscribers", "20", "--hold", "1", timeout=120,
            )
            assert replay.returncode == 0, replay.stderr
            client.spin_until(lambda: len(maps) > 0, 20, "a TopologicalMap")
            _spin_until_quiet(client, maps, quiet_s=2.0, timeout=60)
            final = msg_to_topo_map(maps[-1])  # consistent: every edge names existing places
            late = client.collect(TopologicalMap, "/topo_map", LATCHED)
            client.spin_until(lambda: len(late) > 0, 20, "the latched map for a late subscriber")
            assert late[-1].revision == maps[-1].revision
        finally:
            client.close()
        assert mapper.poll() is None, "mapper died"
    arrays = final.arrays()
    assert final.categories == ("DW", "CR", "1PO", "2PO")
    assert maps[-1].header.frame_id == "map"
    assert len(final) > 30 and arrays.placeholder.sum() > 5 and final.num_edges >= len(final) - 1
    visited = ~arrays.placeholder
    assert np.mean(arrays.category_index[visited] >= 0) > 0.5, "visited places labelled from the rooms"
    assert np.all(arrays.category_index[arrays.placeholder] == -1), "placeholders stay unknown"
    rows, cols = floor.grid.world_to_cell(arrays.positions[:, 0], arrays.positions[:, 1])
    assert np.all(floor.grid.data[rows, cols] == 0), "every place lies in free space"
    revisions = [m.revision for m in maps]
    assert revisions == sorted(revisions) and len(set(revisions)) == len(revisions)


def test_bad_grid_is_rejected_and_the_node_keeps_mapping(ros_env, floor_bag):
    floor, bag = floor_bag
    with process_group(ros_env) as group:
        mapper = group.start_python("-m", "topo_spn.ros.mapper_node")
        client = Client()
        try:
            maps = client.collect(TopologicalMap, "/topo_map", LATCHED)
            grid_pub = client.node.create_publisher(OccupancyGrid, "/map", LATCHED)
            pose_pub = client.node.create_publisher(PoseWithCovarianceStamped, "/amcl_pose", STREAM)
            client.spin_until(lambda: grid_pub.get_subscription_count() > 0, 20, "the mapper's subscription")
            bad = OccupancyGrid()
            bad.info.width, bad.info.height, bad.info.resolution = 10, 10, 0.05
            bad.data = [0] * 7
            grid_pub.publish(bad)
            time.sleep(0.5)
            grid_pub.publish(grid_msg(floor.grid))
            pose = PoseWithCovarianceStamped()
            pose.pose.pose.position.x, pose.pose.pose.position.y = float(floor.poses[0, 1]), float(floor.poses[0, 2])
            for _ in range(40):
                if maps:
                    break
                pose_pub.publish(pose)
                client.executor.spin_once(timeout_sec=0.25)
            client.spin_until(lambda: len(maps) > 0, 20, "a map after the bad grid")
        finally:
            client.close()
        assert mapper.poll() is None
    group_err = mapper.communicate(timeout=10)[1]
    assert "ignored an occupancy grid: grid data has 7 values for 10 x 10" in group_err


def test_min_update_distance_set_at_run_time_thins_the_next_poses(ros_env, floor_bag):
    """The parameter is the mapper's MapperConfig.min_update_distance and may change while
    mapping: a pose nearer than it to the last mapped one is dropped, one beyond it mapped."""
    floor, _ = floor_bag
    xy = floor.poses[:, 1:3]
    start = pose_msg(*map(float, xy[0]))
    far = pose_msg(*map(float, next(p for p in xy if np.hypot(*(p - xy[0])) >= 2.0)))
    with process_group(ros_env) as group:
        mapper = group.start_python("-m", "topo_spn.ros.mapper_node", "--ros-args", "-p", "diagnostics_period:=0.1")
        client = Client()
        try:
            maps, diagnostics, grids, poses = mapper_topics(client)
            setter = client.node.create_client(SetParameters, "/topo_mapper/set_parameters")
            client.spin_until(lambda: poses.get_subscription_count() > 0, 20, "the mapper's pose subscription")
            grids.publish(grid_msg(floor.grid))
            deadline = time.monotonic() + 20
            while not maps and time.monotonic() < deadline:
                poses.publish(start)
                client.executor.spin_once(timeout_sec=0.25)
            client.spin_until(lambda: len(maps) > 0, 5, "the first map")

            def set_distance(value: float) -> None:
                parameter = Parameter(name="min_update_distance", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
                future = setter.call_async(SetParameters.Request(parameters=[parameter]))
                client.spin_until(future.done, 20, "set_parameters")
                assert future.result().results[0].successful, future.result().results[0].reason

            set_distance(10.0)
            revision, received = maps[-1].revision, latest_stat(diagnostics, "poses_received")
            poses.publish(far)
            client.spin_until(lambda: latest_stat(diagnostics, "poses_received") > received, 20, "the far pose received")
            client.executor.spin_once(timeout_sec=0.5)
            assert maps[-1].revision == revision, "a pose nearer than min_update_distance is not mapped"
            set_distance(0.5)
            poses.publish(far)
            client.spin_until(lambda: maps[-1].revision > revision, 20, "the map of the far pose")
        finally:
            client.close()
        assert mapper.poll() is None


def test_invalid_parameter_is_refused_with_the_reason(ros_env):
    result = run_python(ros_env, "-m", "topo_spn.ros.mapper_node", "--ros-args", "-p", "place_separation:=-1.0")
    assert result.returncode != 0
    assert "place_separation" in result.stderr


def test_odometry_poses_drive_the_mapper_when_enabled(ros_env, floor_bag):
    floor, _ = floor_bag
    with process_group(ros_env) as group:
        mapper = group.start_python("-m", "topo_spn.ros.mapper_node", "--ros-args", "-p", "odom_topic:=odom")
        client = Client()
        try:
            maps = client.collect(TopologicalMap, "/topo_map", LATCHED)
            grid_pub = client.node.create_publisher(OccupancyGrid, "/map", LATCHED)
            odom_pub = client.node.create_publisher(Odometry, "/odom", STREAM)
            client.spin_until(lambda: odom_pub.get_subscription_count() > 0, 20, "the odometry subscription")
            grid_pub.publish(grid_msg(floor.grid))
            odom = Odometry()
            odom.pose.pose.position.x, odom.pose.pose.position.y = float(floor.poses[0, 1]), float(floor.poses[0, 2])
            deadline = time.monotonic() + 20
            while not maps and time.monotonic() < deadline:
                odom_pub.publish(odom)
                client.executor.spin_once(timeout_sec=0.25)
        finally:
            client.close()
        assert mapper.poll() is None
    assert maps and len(maps[-1].place_ids) > 0


@pytest.fixture(scope="module")
def classifier_path(tmp_path_factory):
    torch.set_num_threads(1)
    samples = place_samples(generate_floors(3, seed=1), load_category_set("thesis4"))
    classifier = PlaceClassifier.train(samples, ClassifierConfig(epochs=60, scales=(1.0,), calibration_folds=2), category_set="thesis4")
    path = tmp_path_factory.mktemp("classifier") / "classifier.tspn"
    save_place_classifier(path, classifier)
    return path


def test_places_get_evidence_from_the_classifier_without_room_annotations(ros_env, floor_bag, classifier_path, tmp_path):
    floor, bag = floor_bag
    with process_group(ros_env) as group:
        mapper = group.start_python(
            "-m", "topo_spn.ros.mapper_node", "--ros-args", "--params-file", CONFIG,
            "-p", f"classifier_model_path:={classifier_path}",
        )
        client = Client()
        try:
            maps = client.collect(TopologicalMap, "/topo_map", LATCHED)
            replay = run_python(
                ros_env, "-m", "topo_spn.cli", "replay", str(bag), "--rate", "8",
                "--topics", "/map", "/amcl_pose", "--wait-for-subscribers", "20", "--hold", "1", timeout=120,
            )
            assert replay.returncode == 0, replay.stderr
            client.spin_until(lambda: len(maps) > 0, 20, "a TopologicalMap")
            _spin_until_quiet(client, maps, quiet_s=2.0, timeout=60)
        finally:
            client.close()
        assert mapper.poll() is None, "mapper died"
    arrays = msg_to_topo_map(maps[-1]).arrays()
    visited = ~arrays.placeholder
    assert np.all(arrays.category_index == -1), "no room annotations: no observed categories"
    assert arrays.has_evidence[visited].all(), "every visited place has the classifier's likelihoods"
    rows = arrays.evidence[arrays.has_evidence]
    assert np.all(rows > 0) and np.allclose(rows.max(axis=1), 1.0)
    bad = run_python(ros_env, "-m", "topo_spn.ros.mapper_node", "--ros-args", "-p", f"classifier_model_path:={tmp_path / 'nope.tspn'}")
    assert bad.returncode != 0 and "classifier_model_path" in bad.stderr and "no such classifier file" in bad.stderr
