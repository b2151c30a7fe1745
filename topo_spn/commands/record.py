"""``topo-spn record OUT --topics ...``: write live topics to a rosbag2 (like ``ros2 bag record``)."""

from __future__ import annotations

import argparse
import sys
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
    from topo_spn.ros.introspection import IntrospectionError
    from topo_spn.ros.record import BagRecorder
    from topo_spn.ros.spinning import spin_until_stopped, tool_node

    with tool_node("topo_spn_record") as node:
        try:
            recorder = BagRecorder(node, args.out, args.topics, args.storage, args.discovery_timeout)
        except (IntrospectionError, FileExistsError, ValueError) as exc:
            print(f"topo-spn record: {exc}", file=sys.stderr)
            return 1
        print(f"recording {', '.join(args.topics)} to {args.out}", flush=True)
        with recorder:  # Ctrl-C ends the spinning, not the block: the bag is kept
            spin_until_stopped(node, args.duration if args.duration > 0 else None)
    print("recorded " + ", ".join(f"{n} on {t}" for t, n in recorder.stats.messages.items()), flush=True)
    return 0
