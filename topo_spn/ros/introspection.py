"""What ``ros2 topic list -t`` / ``ros2 topic echo`` do, with plain rclpy.

ros2cli and rosidl_runtime_py are not on PyPI, so the pip-only install needs its own:
message classes from type names, messages as plain dicts (for YAML), topic discovery,
and an echo whose subscription QoS is adapted to the publishers
(:func:`~topo_spn.ros.qos.qos_matching_publishers`).
"""

from __future__ import annotations

import array
import importlib
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import rclpy
from rclpy.node import Node

from topo_spn.ros.errors import RosError
from topo_spn.ros.qos import qos_matching_publishers
from topo_spn.ros.spinning import spin_for


class IntrospectionError(RosError, RuntimeError):
    """A topic or type cannot be found or imported."""


def message_class(type_name: str) -> type:
    """The Python class of a ROS type name such as ``topo_spn_msgs/msg/TopologicalMap``."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise IntrospectionError(f"not a message type name: {type_name!r} (expected pkg/msg/Name)")
    package, _, name = parts
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise IntrospectionError(f"message type {type_name} is not installed: {exc}") from exc


def message_to_dict(msg: Any) -> Any:
    """A message as nested dicts/lists of plain Python values, fields in declaration order."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {field: message_to_dict(getattr(msg, field)) for field in msg.get_fields_and_field_types()}
    if isinstance(msg, bytes) and len(msg) == 1:  # a `byte` field (e.g. DiagnosticStatus.level)
        return msg[0]
    if isinstance(msg, (list, tuple, array.array)):
        return [message_to_dict(item) for item in msg]
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, np.generic):
        return msg.item()
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def wait_for_topic(node: Node, topic: str, timeout_s: float) -> list[str]:
    """Type names of ``topic`` once a publisher of it is discovered (polling the graph)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for name, types in node.get_topic_names_and_types():
            if name == topic and node.count_publishers(topic) > 0:
                return types
        time.sleep(0.05)
    raise IntrospectionError(f"no publisher of {topic} appeared within {timeout_s:.1f} s")


def discover_topics(node: Node, wait_s: float) -> list[tuple[str, list[str]]]:
    """All topics the ROS graph knows after ``wait_s`` of discovery, sorted, with their type
    names: without a ros2 daemon that remembers the graph, a fresh node knows none yet."""
    spin_for(node, wait_s, period_s=0.05)
    return sorted(node.get_topic_names_and_types())


def echo(node: Node, topic: str, count: int, timeout_s: float) -> Iterator[Any]:
    """The next ``count`` messages of ``topic`` (0: until Ctrl-C), each as soon as it arrives.

    Raises :class:`IntrospectionError` when no publisher appears, or (with a ``count``) no
    next message arrives, within ``timeout_s``; the wait restarts after each message the
    caller has taken, so a slow consumer does not time the topic out.
    """
    topic = node.resolve_topic_name(topic)
    msg_type = message_class(wait_for_topic(node, topic, timeout_s)[0])
    received: list[Any] = []
    node.create_subscription(msg_type, topic, received.append, qos_matching_publishers(node, topic))
    given = 0
    deadline = time.monotonic() + timeout_s
    while count == 0 or given < count:
        rclpy.spin_once(node, timeout_sec=0.1)
        while received and (count == 0 or given < count):
            yield received.pop(0)
            given += 1
            deadline = time.monotonic() + timeout_s
        if count and time.monotonic() > deadline:
            raise IntrospectionError(f"no message on {topic} within {timeout_s:.1f} s")
