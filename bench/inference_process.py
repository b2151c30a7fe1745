"""The ``spn_inference`` node in its own process, for the benches that talk to it over DDS.

A template model trained here on synthetic floors, the node started on it, and an rclpy
node of the bench's own that publishes TopologicalMaps and time-stamps each SemanticMap's
arrival by the revision it answers.
"""

from __future__ import annotations

import statistics

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from rclpy.node import Node
from topo_spn_msgs.msg import SemanticMap, TopologicalMap

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel
from topo_spn.ros.discovery import use_discovery_profile
from topo_spn.ros.qos import LATCHED


def train_model(maps: list[TopoMap]) -> Path:
    """A default template model trained on ``maps``, in a temporary folder."""
    path = Path(tempfile.mkdtemp(prefix="topo_spn_bench_")) / "model.tspn"
    TemplateModel.train(maps, TemplateConfig(), category_set="thesis4", progress=False).save(path)
    return path


def _private_domain() -> None:
    """The benches' own DDS domain, on this host only, and topo_spn's discovery profile
    (the node inherits both; ``TOPO_SPN_DDS_PROFILE=off`` measures Fast DDS's defaults)."""
    os.environ.setdefault("ROS_DOMAIN_ID", "91")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_discovery_profile()


def start_node(model_path: Path, partitions: int, namespace: str = "", respawn: bool = False) -> subprocess.Popen:
    """The node, under ``namespace`` (e.g. ``/robot1``) if given: one of several robots;
    with ``respawn``, as a child of a parent that forks it again when it dies."""
    _private_domain()
    remap = ["-r", f"__ns:={namespace}"] if namespace else []
    return subprocess.Popen(
        [sys.executable, "-m", "topo_spn.ros.inference_node", *(["--respawn"] if respawn else []), "--ros-args",
         "-p", f"model_path:={model_path}", "-p", f"partitions:={partitions}", "-p", "publish_markers:=false", *remap],
        start_new_session=True,
    )


def stop_node(process: subprocess.Popen) -> None:
    os.killpg(process.pid, signal.SIGINT)
    process.wait(timeout=10)


@dataclass
class BenchClient:
    """The bench's rclpy node: a TopologicalMap publisher and SemanticMap arrival times."""

    node: Node
    publisher: object
    replies: dict[int, float] = field(default_factory=dict)

    def wait_for_node(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)


def attach_client(node: Node, namespace: str = "") -> BenchClient:
    """A BenchClient on ``node`` for the spn_inference node under ``namespace``; one node can
    hold several (one per robot)."""
    prefix = f"{namespace}/" if namespace else ""
    client = BenchClient(node, node.create_publisher(TopologicalMap, f"{prefix}topo_map", LATCHED))
    node.create_subscription(
        SemanticMap, f"{prefix}semantic_map", lambda m: client.replies.setdefault(m.map_revision, time.perf_counter()), LATCHED
    )
    return client


@contextmanager
def bench_client(name: str, namespace: str = "") -> Iterator[BenchClient]:
    _private_domain()
    rclpy.init()
    node = rclpy.create_node(name)
    try:
        yield attach_client(node, namespace)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def latency_summary(values: list[float]) -> str:
    """Median, p90 and min of latencies (ms), sorted or not, and how many there are."""
    values = sorted(values)
    p90 = values[int(0.9 * (len(values) - 1))]
    return f"median {statistics.median(values):7.1f} ms  p90 {p90:7.1f} ms  min {values[0]:7.1f} ms  ({len(values)} replies)"
