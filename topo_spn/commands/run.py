"""``topo-spn run``: both nodes in one process, for users without ``ros2 launch``.

``topo_mapper`` and ``spn_inference`` share one single-threaded executor; parameters come
from params files (default: the package's config/topo_mapper.yaml and
config/spn_inference.yaml) and any further ``--ros-args``. ``--namespace robot1`` puts both
nodes, and so every relative topic they use, under ``/robot1``: one process per robot on a
shared DDS network.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topo_spn.models.registry import method_names


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run",
        help="run topo_mapper and spn_inference in one process",
        description="Run both nodes in one process. Anything after --ros-args goes to ROS, "
        "e.g. --ros-args -p topo_mapper:label_visited_from_rooms:=true (node-specific "
        "parameters are prefixed with the node name).",
    )
    parser.add_argument("--model", help="model file for spn_inference (sets its model_path)")
    parser.add_argument("--method", choices=method_names(), help="spn_inference method")
    parser.add_argument(
        "--namespace", default="",
        help="namespace of both nodes and their topics, e.g. robot1 (one process per robot on one network)",
    )
    parser.add_argument(
        "--params-file", action="append", type=Path, default=None,
        help="ROS params file (repeatable; default: config/topo_mapper.yaml and config/spn_inference.yaml)",
    )
    parser.set_defaults(func=run)


def ros_arguments(args: argparse.Namespace) -> list[str]:
    """The ROS command line both nodes are initialised with."""
    from topo_spn.config_files import find_config
    from topo_spn.ros.spinning import absolute_namespace

    files = args.params_file or [find_config("topo_mapper.yaml"), find_config("spn_inference.yaml")]
    ros = ["--ros-args"]
    for path in files:
        ros += ["--params-file", str(path)]
    if args.model:
        ros += ["-p", f"spn_inference:model_path:={args.model}"]
    if args.method:
        ros += ["-p", f"spn_inference:method:={args.method}"]
    if absolute_namespace(args.namespace) != "/":
        ros += ["-r", f"__ns:={absolute_namespace(args.namespace)}"]
    extra = [a for a in args.ros_args if a != "--ros-args"]
    return ros + extra


def run(args: argparse.Namespace) -> int:
    from topo_spn.ros.inference_node import SpnInferenceNode
    from topo_spn.ros.mapper_node import TopoMapperNode
    from topo_spn.ros.spinning import namespace_problem, spin_nodes

    if (problem := namespace_problem(args.namespace)) is not None:
        print(f"topo-spn run: {problem}", file=sys.stderr)
        return 2
    for path in args.params_file or []:
        if not path.is_file():
            print(f"topo-spn run: no such params file: {path}", file=sys.stderr)
            return 2
    return spin_nodes("topo-spn run", [TopoMapperNode, SpnInferenceNode], ["topo-spn", *ros_arguments(args)])
