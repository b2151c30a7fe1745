"""``topo-spn report``: the thesis' place-grid experiments on COLD, with its figures.

Floor-wise cross-validation (train on all floors but one, test on it), then PNG figures
(training likelihood, map completion, novelty, map update, rotation), ``results.json`` and
``summary.md`` under OUT (see :mod:`topo_spn.evaluation.place_grid_study.experiment`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "report",
        help="run the thesis' place-grid experiments on COLD and draw its figures",
        description="Cross-validate the place-grid SPN over the floors of a COLD building and write "
        "figures/*.png, results.json and summary.md to OUT.",
    )
    parser.add_argument("--cold", type=Path, default=Path("../shared/data/cold"), help="COLD data folder")
    parser.add_argument("--building", default="Stockholm", help="building whose floors are the folds")
    parser.add_argument("--config", type=Path, help="training settings (default: config/training/place_grid.yaml)")
    parser.add_argument("--out", type=Path, default=Path("out/place_grid_report"), help="output folder")
    parser.add_argument("--folds", help="comma-separated held-out floors (default: every floor)")
    parser.add_argument("--orientations", type=int, default=8, help="k of the rotation-invariant SPN")
    parser.add_argument("--seed", type=int, default=0, help="seed of the occlusions")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (default 1: the grid SPN's tensors are small)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from topo_spn.errors import TopoSpnError
    from topo_spn.evaluation.place_grid_study.experiment import ExperimentConfig, cross_validate, load_floors
    from topo_spn.evaluation.place_grid_study.output import write_report
    from topo_spn.models.place_grid.model import PlaceGridSettings, default_settings_path

    torch.set_num_threads(max(args.threads, 1))
    experiment = ExperimentConfig(orientations=args.orientations, seed=args.seed)
    try:
        settings = PlaceGridSettings.from_yaml(args.config or default_settings_path())
        floors = load_floors(args.cold, args.building, settings.data.categories, settings.data.drop_unknown)
    except TopoSpnError as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    held_out = args.folds.split(",") if args.folds else list(floors)
    if len(floors) < 2 or any(f not in floors for f in held_out):
        print(f"report: cannot hold out {held_out}: the floors are {list(floors)} (need two or more)", file=sys.stderr)
        return 2
    results = cross_validate(floors, settings.model, experiment, held_out, progress=not args.no_progress)
    for path in write_report(results, experiment, args.out):
        print(path)
    print((args.out / "summary.md").read_text())
    return 0
