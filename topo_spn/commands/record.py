"""``topo-spn record OUT --topics ...``: write live topics to a rosbag2 (like ``ros2 bag record``)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("record", help="write live topics to a rosbag2 (like `ros2 bag record`)")
    parser.add_argument("out", type=Path, help="bag directory to create")
    parser.add_argument("--topics", nargs="+", required=True, help="topics to record")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: until Ctrl-C)")
    parser.add_argument("--discovery-timeout", type=float, default=10.0, help="seconds to wait for each topic")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from topo_spn.ros.introspection import IntrospectionError
    from topo_spn.ros.record import BagRecorder
    from topo_spn.ros.spinning import tool_node

    with tool_node("topo_spn_record") as node:
        try:
            recorder = BagRecorder(node, args.out, args.topics, args.storage, args.discovery_timeout)
        except (IntrospectionError, FileExistsError, ValueError) as exc:
            print(f"topo-spn record: {exc}", file=sys.stderr)
            return 1
        print(f"recording {', '.join(args.topics)} to {args.out}", flush=True)
        deadline = time.monotonic() + args.duration
        try:
            while args.duration <= 0 or time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            stats = recorder.close()  # before tool_node destroys the node and shuts rclpy down
    print("recorded " + ", ".join(f"{n} on {t}" for t, n in stats.messages.items()), flush=True)
    return 0
