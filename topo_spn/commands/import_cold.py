"""``topo-spn import-cold SRC OUT``: the COLD topological maps as sequence bags.

One bag per sequence at ``OUT/<building>/<sequence>`` (see :mod:`topo_spn.data.bags`), then a
per-building summary, so an import can be checked against the dataset's known sizes. Buildings
and sequences are the folders of ``SRC/topomaps`` (see :mod:`topo_spn.data.cold`), so a building
added in the COLD layout imports as Stockholm and Freiburg do.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    # No choices= from topo_spn.data: importing it (rosbags, numpy) would slow down --help;
    # run() checks the values.
    parser = subparsers.add_parser(
        "import-cold",
        help="convert the COLD maps and floor plans into sequence bags",
        description="Read COLD (SRC holds topomaps/<building>/<sequence>/ and "
        "groundtruth/<building>/<floor or sequence>/) and write one bag per sequence to "
        "OUT/<building>/<sequence>. Every building folder found is imported.",
    )
    parser.add_argument("src", type=Path, metavar="SRC", help="COLD data folder, e.g. ../shared/data/cold")
    parser.add_argument("out", type=Path, metavar="OUT", help="output folder for the bags")
    parser.add_argument("--storage", default="mcap", help="bag storage: mcap (default) or sqlite3")
    parser.add_argument("--building", help="import only this building (a folder of SRC/topomaps, e.g. Freiburg)")
    parser.add_argument("--sequences", default="*", metavar="PATTERN", help="shell pattern on sequence names")
    parser.add_argument("--overwrite", action="store_true", help="replace existing bags")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


@dataclass
class BuildingSummary:
    """Per-building sizes, the numbers the COLD dataset is usually described by."""

    places: list[int] = field(default_factory=list)
    visited: list[int] = field(default_factory=list)
    edges: list[int] = field(default_factory=list)

    def row(self, building: str) -> str:
        n = len(self.places)
        return (
            f"{building:<10} {n:>9} {sum(self.places) / n:>11.2f} {sum(self.visited) / n:>14.2f} "
            f"{sum(self.edges) / n:>10.2f}"
        )


SUMMARY_HEADER = f"{'building':<10} {'sequences':>9} {'places/map':>11} {'visited/map':>14} {'edges/map':>10}"


def run(args: argparse.Namespace) -> int:
    from topo_spn.data.bags import STORAGES, write_sequence_bag
    from topo_spn.data.cold import iter_cold_sequences
    from topo_spn.errors import TopoSpnError

    if args.storage not in STORAGES:
        print(f"import-cold: unknown storage {args.storage!r}; use one of {sorted(STORAGES)}", file=sys.stderr)
        return 2
    summaries: dict[str, BuildingSummary] = {}
    try:
        for seq in iter_cold_sequences(args.src, args.building, args.sequences, progress=not args.no_progress):
            write_sequence_bag(seq, args.out / seq.name, storage=args.storage, overwrite=args.overwrite)
            building = seq.name.split("/")[0]
            summary = summaries.setdefault(building, BuildingSummary())
            summary.places.append(len(seq.topo_map))
            summary.visited.append(sum(not p.placeholder for p in seq.topo_map.places.values()))
            summary.edges.append(seq.topo_map.num_edges)
    except TopoSpnError as exc:
        print(f"import-cold: {exc}", file=sys.stderr)
        return 1
    if not summaries:
        print(f"import-cold: no sequences matching {args.sequences!r} under {args.src}", file=sys.stderr)
        return 1
    print(f"wrote {sum(len(s.places) for s in summaries.values())} bags to {args.out}")
    print(SUMMARY_HEADER)
    for building, summary in summaries.items():
        print(summary.row(building))
    return 0
