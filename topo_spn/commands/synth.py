"""``topo-spn synth``: generate synthetic office floors as sequence bags.

The embedded default dataset: it needs no download, so the demo and the tests run anywhere.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# Floors drawn into --figure at most; more panels would be too small to read.
_FIGURE_FLOORS = 4


def _count(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _seed(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth",
        help="generate synthetic office floors as sequence bags",
        description="Generate procedural office floors (corridors, doorways, offices and other rooms), "
        "each with an occupancy grid, room annotations, a robot tour at 10 Hz and a labelled topological "
        "map, and write one bag per floor (OUT/floor_000, ...) in the layout of the COLD import. "
        "The same --seed always gives the same floors.",
    )
    parser.add_argument("out", type=Path, metavar="OUT", help="output directory")
    parser.add_argument("--floors", type=_count, default=4, help="number of floors (default: 4)")
    parser.add_argument("--seed", type=_seed, default=0, help="building seed (default: 0)")
    parser.add_argument(
        "--storage", choices=("mcap", "sqlite3"), default="mcap", help="rosbag2 storage (default: mcap)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace existing bags")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--figure", type=Path, metavar="PNG", help=f"also draw the first {_FIGURE_FLOORS} floors into this image"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from topo_spn.data.bags import BagError
    from topo_spn.data.synth import generate_floor, write_floors

    try:
        paths = write_floors(
            args.out,
            args.floors,
            args.seed,
            storage=args.storage,
            overwrite=args.overwrite,
            progress=not args.no_progress,
        )
    except BagError as exc:
        print(f"topo-spn synth: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {len(paths)} {args.storage} bag(s) to {args.out}")
    if args.figure:
        from topo_spn.viz.synthetic_floors import draw_floors

        floors = [generate_floor(args.seed, floor=i) for i in range(min(args.floors, _FIGURE_FLOORS))]
        print(f"drew {len(floors)} floor(s) into {draw_floors(floors, args.figure)}")
    return 0
