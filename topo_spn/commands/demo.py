"""``topo-spn demo``: the main job of the README (see :mod:`topo_spn.demo.pipeline`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="end-to-end demo on generated floors: train, map and infer over DDS, report",
        description="Generate synthetic floors, train a template model, run topo_mapper and "
        "spn_inference as separate processes on a replayed held-out floor, record their "
        "output and report what they found. No downloads.",
    )
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="working folder (default: out/demo)")
    parser.add_argument("--floors", type=int, default=9, help="floors to generate; the last is held out (default 9)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the floors")
    parser.add_argument("--rate", type=float, default=8.0, help="replay speed factor (default 8)")
    parser.add_argument("--partitions", type=int, default=40, help="K of the instance SPN (default 40)")
    parser.add_argument("--tour-poses", type=int, default=None, help="replay only the first N poses (quick runs)")
    parser.add_argument(
        "--labels", choices=("classifier", "rooms"), default="classifier",
        help="evidence of visited places: a place classifier (default, as on a robot) or the room annotations",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from topo_spn.demo.pipeline import DemoConfig, DemoError, run_demo

    if args.floors < 2:
        print("topo-spn demo: --floors must be at least 2 (one is held out)", file=sys.stderr)
        return 2
    start = time.monotonic()
    config = DemoConfig(args.out, args.floors, args.seed, args.rate, args.partitions, tour_poses=args.tour_poses, labels=args.labels)
    try:
        report = run_demo(config)
    except (DemoError, ValueError) as exc:
        print(f"topo-spn demo: {exc}", file=sys.stderr)
        return 1
    print("\n== topo_spn demo report ==")
    for line in report.lines():
        print(line)
    print(f"semantic map figure: {args.out / 'semantic_map.png'}")
    print(f"demo finished in {time.monotonic() - start:.0f} s")
    return 0
