"""``topo-spn inspect``: list live topics with types, or echo a topic as YAML.

The pip-only stand-in for ``ros2 topic list -t`` and ``ros2 topic echo``.
"""

from __future__ import annotations

import argparse
import sys


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "inspect",
        help="list live topics with their types, or echo one topic as YAML",
        description="Without TOPIC: list topics and types (like `ros2 topic list -t`). "
        "With TOPIC: print messages as YAML documents (like `ros2 topic echo`).",
    )
    parser.add_argument("topic", nargs="?", help="topic to echo, e.g. /topo_map")
    parser.add_argument("--count", type=int, default=1, help="messages to echo before exiting (0 = until Ctrl-C)")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for a publisher / message")
    parser.add_argument("--wait", type=float, default=2.0, help="seconds of discovery before listing topics")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import yaml

    from topo_spn.ros.introspection import IntrospectionError, discover_topics, echo, message_to_dict
    from topo_spn.ros.spinning import tool_node

    try:
        with tool_node("topo_spn_inspect") as node:
            if args.topic is None:
                for name, types in discover_topics(node, args.wait):
                    print(f"{name} [{', '.join(types)}]")
                return 0
            for message in echo(node, args.topic, args.count, args.timeout):
                print(yaml.safe_dump(message_to_dict(message), sort_keys=False, width=120), end="---\n", flush=True)
            return 0
    except IntrospectionError as exc:
        print(f"topo-spn inspect: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0

