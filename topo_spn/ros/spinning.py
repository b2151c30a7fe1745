"""Process-level plumbing every topo_spn executable shares: init, spin, clean shutdown.

Nodes are built by factories so that a node refusing its start-up parameters
(:class:`~topo_spn.ros.parameters.ParameterValueError`) ends the process with the reason
and exit code 2, and Ctrl-C / SIGTERM end it quietly with every node destroyed. The
command-line tools get a plain node (:func:`tool_node`) and spin it for a while
(:func:`spin_for`, :func:`spin_until_stopped`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import rclpy
from rclpy.exceptions import InvalidNamespaceException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.validate_namespace import validate_namespace

from topo_spn.ros.discovery import use_discovery_profile
from topo_spn.ros.parameters import ParameterValueError


def spin_nodes(program: str, factories: Sequence[Callable[[], Node]], args: list[str] | None = None) -> int:
    """Initialise rclpy with ``args`` (default ``sys.argv``), build the nodes and spin them
    on one single-threaded executor until shutdown; returns the process exit code.

    Single-threaded on purpose: every callback is short (heavy work, the SPN inference,
    runs on the inference node's own worker thread), and a multi-threaded executor's
    threads only compete for the GIL — measured across processes at 153 places, the
    SemanticMap latency median fell from 46 to 32 ms and its p90 from 183 to 35 ms."""
    use_discovery_profile()
    rclpy.init(args=sys.argv if args is None else args)
    nodes: list[Node] = []
    try:
        for factory in factories:
            nodes.append(factory())
    except ParameterValueError as exc:
        print(f"{program}: {exc}", file=sys.stderr)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


@contextmanager
def tool_node(name: str) -> Iterator[Node]:
    """A plain node for a command-line tool, with rclpy initialised around it."""
    use_discovery_profile()
    rclpy.init()
    node = rclpy.create_node(name)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def spin_for(node: Node, seconds: float | None, period_s: float = 0.1) -> None:
    """Run ``node``'s callbacks for ``seconds`` (None: until stopped); Ctrl-C and an external
    shutdown propagate. What keeps a tool's node in the graph, e.g. offering latched data."""
    deadline = None if seconds is None else time.monotonic() + seconds
    while deadline is None or time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=period_s)


def spin_until_stopped(node: Node, seconds: float | None) -> None:
    """:func:`spin_for`, ended early and normally by Ctrl-C or an external shutdown: for a
    tool whose result is what it gathered until stopped (a recording), which is kept."""
    try:
        spin_for(node, seconds)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def absolute_namespace(namespace: str) -> str:
    """``robot1`` or ``/robot1/`` -> ``/robot1``; an empty namespace stays the root ``/``."""
    return "/" + namespace.strip("/")


def namespace_problem(namespace: str) -> str | None:
    """Why ``namespace`` is not a valid ROS namespace, or None: checked before rclpy starts,
    which would otherwise fail with a traceback when the first node is created."""
    try:
        validate_namespace(absolute_namespace(namespace))
    except InvalidNamespaceException as exc:
        return f"--namespace {namespace!r}: {exc}"
    return None
