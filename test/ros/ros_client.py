"""An in-test rclpy client: a node that collects messages from the nodes under test."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import rclpy
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from rclpy.node import Node

from topo_spn.data.grid import OccupancyGrid


class Client:
    """A node in the test process; ``rclpy`` is initialised for its lifetime."""

    def __init__(self, name: str = "test_client") -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node: Node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def collect(self, msg_type: type, topic: str, qos) -> list[Any]:
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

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
