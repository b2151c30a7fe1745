"""``topo-spn replay BAG``: publish a rosbag2 onto live topics (like ``ros2 bag play``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("replay", help="publish a rosbag2 onto live topics (like `ros2 bag play`)")
    parser.add_argument("bag", type=Path, help="rosbag2 directory (mcap or sqlite3)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    parser.add_argument("--topics", nargs="+", help="replay only these topics")
    parser.add_argument(
        "--wait-for-subscribers", type=float, default=0.0, metavar="S",
        help="wait up to S seconds for a subscriber on each stream topic before starting",
    )
    parser.add_argument(
        "--hold", type=float, default=1.0, metavar="S",
        help="keep publishing latched topics for S seconds after the last message (-1: until Ctrl-C)",
    )
    parser.add_argument(
        "--skip-corrupt", action="store_true",
        help="replay what can be read of a damaged bag (messages that fail to decode are skipped) instead of refusing it",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from topo_spn.errors import TopoSpnError
    from topo_spn.ros.replay import BagReplayer
    from topo_spn.ros.spinning import spin_for, tool_node

    try:
        with tool_node("topo_spn_replay") as node:
            replayer = BagReplayer(node, args.bag, args.topics, args.rate, skip_corrupt=args.skip_corrupt)
            stats = replayer.play(args.wait_for_subscribers)
            for warning in stats.warnings:
                print(f"topo-spn replay: warning: {warning}", file=sys.stderr, flush=True)
            print(f"replayed {stats.messages} messages on {', '.join(stats.topics)} in {stats.duration_s:.2f} s", flush=True)
            spin_for(node, None if args.hold < 0 else args.hold)  # late subscribers still get latched data
        return 0
    except (TopoSpnError, ValueError) as exc:
        print(f"topo-spn replay: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
