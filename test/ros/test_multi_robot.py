"""Several robots on one DDS network, told apart by namespace: ``topo-spn run --namespace``,
and two robots' topo_mapper + spn_inference processes (four processes, real Fast DDS), each
robot fed its own synthetic floor, whose beliefs must never mix."""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field

import pytest
import torch
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
from processes import process_group, run_python
from ros_client import Client, grid_msg
from topo_spn_msgs.msg import SemanticMap, TopologicalMap

from topo_spn.commands.run import ros_arguments
from topo_spn.data.sequence import Sequence
from topo_spn.data.synth import generate_floor, generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel
from topo_spn.ros.qos import LATCHED, STREAM
from topo_spn.spn.learning import FitConfig

# What each namespace's nodes publish (besides the shared, absolute /diagnostics), by type.
OUTPUTS = {
    "topo_map": "topo_spn_msgs/msg/TopologicalMap",
    "topo_map/markers": "visualization_msgs/msg/MarkerArray",
    "semantic_map": "topo_spn_msgs/msg/SemanticMap",
    "semantic_map/markers": "visualization_msgs/msg/MarkerArray",
    "novelty": "std_msgs/msg/Float64",
}
POSES_PER_ROBOT = 12
POSE_STRIDE = 20  # every 2 s of the tour: a dozen map updates per robot


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    torch.set_num_threads(1)
    category_set = load_category_set("thesis4")
    maps = [category_set.apply(f.topo_map) for f in generate_floors(4, seed=3)]
    config = TemplateConfig(train_partitions=5, fit=FitConfig(method="soft_em", epochs=10, progress=False))
    path = tmp_path_factory.mktemp("model") / "model.tspn"
    TemplateModel.train(maps, config, category_set="thesis4", progress=False).save(path)
    return path


def _run_args(namespace: str) -> argparse.Namespace:
    """``topo-spn run --namespace NAMESPACE``, parsed."""
    return argparse.Namespace(namespace=namespace, params_file=None, model=None, method=None, ros_args=[])


@pytest.mark.parametrize("given", ["robot1", "/robot1", "/robot1/"])
def test_run_namespace_remaps_both_nodes_under_it(given):
    arguments = ros_arguments(_run_args(given))
    assert arguments[0] == "--ros-args"
    assert [arguments[i + 1] for i, a in enumerate(arguments) if a == "-r"] == ["__ns:=/robot1"]


@pytest.mark.parametrize("given", ["", "/"])
def test_run_without_a_namespace_remaps_nothing(given):
    assert "-r" not in ros_arguments(_run_args(given))


def test_run_refuses_an_invalid_namespace(ros_env):
    result = run_python(ros_env, "-m", "topo_spn.cli", "run", "--namespace", "2nd robot", timeout=30)
    assert result.returncode == 2 and "--namespace '2nd robot'" in result.stderr


def _publishers(client: Client, topic: str) -> set[tuple[str, str]]:
    return {(info.node_namespace, info.node_name) for info in client.node.get_publishers_info_by_topic(topic)}


def _namespaced_outputs(client: Client, namespaces: list[str]) -> bool:
    """Whether every output topic of every namespace is in the graph, with its type, and
    published by that namespace's node (the test's own subscriptions would list a topic too)."""
    graph = dict(client.node.get_topic_names_and_types())
    return all(
        graph.get(f"{ns}/{topic}") == [msg_type] and {node_ns for node_ns, _ in _publishers(client, f"{ns}/{topic}")} == {ns}
        for ns in namespaces
        for topic, msg_type in OUTPUTS.items()
    )


def test_topo_spn_run_namespace_puts_both_nodes_and_their_topics_under_it(ros_env, model_path):
    with process_group(ros_env) as group:
        runner = group.start_python("-m", "topo_spn.cli", "run", "--namespace", "robot7", "--model", str(model_path))
        client = Client()
        try:
            expected_nodes = {("topo_mapper", "/robot7"), ("spn_inference", "/robot7")}
            client.spin_until(
                lambda: _namespaced_outputs(client, ["/robot7"]) and expected_nodes <= set(client.node.get_node_names_and_namespaces()),
                30, "both nodes and their outputs under /robot7",
            )
            graph = dict(client.node.get_topic_names_and_types())
            publishers = {topic: _publishers(client, f"/robot7/{topic}") for topic in OUTPUTS}
        finally:
            client.close()
        assert runner.poll() is None, runner.communicate(timeout=10)[1]
    assert not {f"/{topic}" for topic in OUTPUTS} & set(graph), "an output left outside the namespace"
    assert {"/robot7/map", "/robot7/amcl_pose"} <= set(graph), "inputs are relative too"
    for topic, found in publishers.items():
        assert found == {("/robot7", "topo_mapper" if topic.startswith("topo_map") else "spn_inference")}, topic


@dataclass
class Robot:
    """One robot of the test: its floor, the test's publishers of its inputs, and what its
    nodes published. Every pose it is sent is stamped ``stamp_base + i`` seconds; maps and
    beliefs carry the stamp of the pose they come from, so each names the robot it is from."""

    namespace: str
    floor: Sequence
    stamp_base: int
    grid_pub: object = None
    pose_pub: object = None
    maps: list[TopologicalMap] = field(default_factory=list)
    beliefs: list[SemanticMap] = field(default_factory=list)

    def connect(self, client: Client) -> None:
        self.maps = client.collect(TopologicalMap, f"{self.namespace}/topo_map", LATCHED)
        self.beliefs = client.collect(SemanticMap, f"{self.namespace}/semantic_map", LATCHED)
        self.grid_pub = client.node.create_publisher(OccupancyGrid, f"{self.namespace}/map", LATCHED)
        self.pose_pub = client.node.create_publisher(PoseWithCovarianceStamped, f"{self.namespace}/amcl_pose", STREAM)

    def pose(self, i: int) -> PoseWithCovarianceStamped:
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        msg.header.stamp.sec = self.stamp_base + i
        row = self.floor.poses[i * POSE_STRIDE]
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(row[1]), float(row[2])
        msg.pose.pose.orientation.w = 1.0
        return msg

    def answered(self) -> bool:
        """Whether the newest map has its beliefs."""
        return bool(self.maps) and any(b.map_revision == self.maps[-1].revision for b in self.beliefs)

    def stamps(self) -> range:
        return range(self.stamp_base, self.stamp_base + POSES_PER_ROBOT)


def _start_robot(group, namespace: str, model_path) -> None:
    remap = ["-r", f"__ns:={namespace}"]
    group.start_python("-m", "topo_spn.ros.mapper_node", "--ros-args", "--params-file", "config/topo_mapper.yaml", *remap)
    group.start_python(
        "-m", "topo_spn.ros.inference_node", "--ros-args", "--params-file", "config/spn_inference.yaml",
        "-p", f"model_path:={model_path}", *remap,
    )


def _drive(client: Client, robots: list[Robot]) -> None:
    """Each robot its grid, then its poses, the robots interleaved; then spin until every
    robot's newest map is answered and no map came for a while (the mappers are done)."""
    for robot in robots:
        robot.grid_pub.publish(grid_msg(robot.floor.grid))
    time.sleep(0.5)  # the latched grids reach the mappers before the first pose
    for i in range(POSES_PER_ROBOT):
        for robot in robots:
            robot.pose_pub.publish(robot.pose(i))
        client.executor.spin_once(timeout_sec=0.1)
    quiet_since, counts = time.monotonic(), None
    deadline = quiet_since + 40
    while time.monotonic() - quiet_since < 1.5 or not all(r.answered() for r in robots):
        assert time.monotonic() < deadline, f"robots not answered: {[(r.namespace, len(r.maps), len(r.beliefs)) for r in robots]}"
        client.executor.spin_once(timeout_sec=0.05)
        if counts != (now := [len(r.maps) for r in robots]):
            quiet_since, counts = time.monotonic(), now


def test_two_robots_on_one_network_get_their_own_beliefs_only(ros_env, model_path):
    robots = [Robot("/robot1", generate_floor(21), 1000), Robot("/robot2", generate_floor(22), 2000)]
    with process_group(ros_env) as group:
        for robot in robots:
            _start_robot(group, robot.namespace, model_path)
        client = Client("third_process")
        try:
            for robot in robots:
                robot.connect(client)
            client.spin_until(
                lambda: all(r.grid_pub.get_subscription_count() and r.pose_pub.get_subscription_count() for r in robots),
                40, "both robots' mappers",
            )
            _drive(client, robots)
            client.spin_until(lambda: _namespaced_outputs(client, [r.namespace for r in robots]), 20, "both robots' outputs")
            graph = dict(client.node.get_topic_names_and_types())
        finally:
            client.close()
        assert all(child.poll() is None for child in group.children), "a node died"
    for topic, msg_type in OUTPUTS.items():
        assert all(graph[f"{r.namespace}/{topic}"] == [msg_type] for r in robots)
        assert f"/{topic}" not in graph
    finals = {r.namespace: r.maps[-1] for r in robots}
    assert list(finals["/robot1"].place_x) != list(finals["/robot2"].place_x), "the floors must differ for the check to mean anything"
    for robot in robots:
        assert {m.header.stamp.sec for m in robot.maps} <= set(robot.stamps()), f"{robot.namespace} got another robot's map"
        assert {b.header.stamp.sec for b in robot.beliefs} <= set(robot.stamps()), f"{robot.namespace} got another robot's beliefs"
        answer = next(b for b in robot.beliefs if b.map_revision == robot.maps[-1].revision)
        assert list(answer.place_ids) == list(robot.maps[-1].place_ids)
        assert len(robot.maps[-1].place_ids) > 5
