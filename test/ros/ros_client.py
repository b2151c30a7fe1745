"""An in-test rclpy client: a node that collects messages from the nodes under test."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from rclpy.node import Node
from topo_spn_msgs.msg import TopologicalMap

from topo_spn.data.grid import OccupancyGrid
from topo_spn.ros.discovery import use_discovery_profile
from topo_spn.ros.qos import LATCHED, STREAM

RESEND_S = 2.0  # how long a service request waits for its answer before it is sent again


class Client:
    """A node in the test process; ``rclpy`` is initialised for its lifetime."""

    def __init__(self, name: str = "test_client") -> None:
        use_discovery_profile()  # as every topo_spn process does: late joiners find it at once
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node: Node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def collect(self, msg_type: type, topic: str, qos) -> list[Any]:
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def answer(self, caller: Any, request: Any, what: str, timeout: float = 20.0) -> Any:
        """The first answer of the service client ``caller`` to ``request``, sent again every
        RESEND_S until one comes: a request (or its answer) sent before DDS has matched both
        ends of a new client is lost, even after ``wait_for_service``. A repeated transition
        is refused once the first is done; the other requests the tests send are idempotent."""
        assert caller.wait_for_service(timeout_sec=timeout), f"{what} is not offered"
        deadline = time.monotonic() + timeout
        futures = []
        while not (done := [future for future in futures if future.done()]):
            assert time.monotonic() < deadline, f"no answer of {what} within {timeout} s"
            futures.append(caller.call_async(request))
            resend = time.monotonic() + RESEND_S
            while time.monotonic() < resend and not any(future.done() for future in futures):
                self.executor.spin_once(timeout_sec=0.05)
        return done[0].result()

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def latest_stat(diagnostics: list[Any], key: str) -> int:
    """The highest value of counter ``key`` in the first status of the /diagnostics messages
    received so far (counters only grow; 0 before any)."""
    values = [int({kv.key: kv.value for kv in d.status[0].values}.get(key, 0)) for d in diagnostics]
    return max(values, default=0)


def publish_each_until_rejected(client: Client, publisher: Any, diagnostics: list[Any], msgs: list[Any], counter: str = "maps_rejected") -> None:
    """Publish ``msgs`` one at a time, each after the node's ``counter`` on /diagnostics has
    counted the previous one: every bad input must be refused on its own, not coalesced away."""
    start = latest_stat(diagnostics, counter)
    for count, msg in enumerate(msgs, start=1):
        publisher.publish(msg)
        client.spin_until(lambda: latest_stat(diagnostics, counter) >= start + count, 20, f"rejection of input {count}")


def grid_msg(grid: OccupancyGrid) -> OccupancyGridMsg:
    """``grid`` (topo_spn.data.grid) as the nav_msgs/OccupancyGrid a map server publishes."""
    msg = OccupancyGridMsg()
    msg.info.width, msg.info.height, msg.info.resolution = grid.width, grid.height, grid.resolution
    msg.info.origin.position.x, msg.info.origin.position.y = grid.origin_x, grid.origin_y
    msg.info.origin.orientation.w = 1.0
    msg.data = grid.data.reshape(-1).tolist()
    return msg


def pose_msg(x: float, y: float, quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)) -> PoseWithCovarianceStamped:
    """An AMCL pose at (x, y), turned by ``quaternion`` (x, y, z, w)."""
    msg = PoseWithCovarianceStamped()
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion
    return msg


class MapperTopics(NamedTuple):
    """A test's ends of a topo_mapper's topics: the maps and /diagnostics it published so
    far, and publishers of its grid and pose inputs."""

    maps: list[Any]
    diagnostics: list[Any]
    grids: Any
    poses: Any


def mapper_topics(client: Client) -> MapperTopics:
    return MapperTopics(
        client.collect(TopologicalMap, "/topo_map", LATCHED),
        client.collect(DiagnosticArray, "/diagnostics", 10),
        client.node.create_publisher(OccupancyGridMsg, "/map", LATCHED),
        client.node.create_publisher(PoseWithCovarianceStamped, "/amcl_pose", STREAM),
    )
