"""``topo-spn eval``: the template method against baselines on held-out COLD maps.

For every data setting (``--data``: the category set, unknown places dropped or kept, whole
maps or their largest component) and every fold of the chosen split groups
(cross-building: Stockholm <-> Freiburg; floors: each Stockholm floor held out), trains the
template model and the baselines on the fold's training maps and runs the protocols of
docs/design.md §8 on its test maps; prints one table per (data setting, group, protocol) and
optionally writes everything as JSON, one section per data setting.

With ``--classifier`` it runs the classifier-evidence protocol instead
(:mod:`topo_spn.evaluation.classifier_protocol`): the place classifier's likelihoods as the
only evidence at visited places, scored for the classifier alone, the template model and the
pairwise MRF (default data setting thesis4+UN).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

COLD_ENV = "TOPO_SPN_COLD_DIR"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="evaluate the template method and baselines on held-out COLD maps",
        description="Train per fold, then map completion (random 20%%, whole rooms, a ball around a "
        "place), noisy local evidence (ours and GraphSPN's) and novelty AUROC for class swaps, against "
        "majority / neighbour vote / pairwise MRF, once per data setting.",
    )
    parser.add_argument("--cold", type=Path, metavar="DIR", help=f"COLD data folder (default: ${COLD_ENV})")
    parser.add_argument("--config", type=Path, metavar="YAML", help="training settings (default: config/training/template.yaml)")
    parser.add_argument("--groups", default="cross-building,floors", help="comma-separated split groups")
    parser.add_argument("--protocols", help="comma-separated protocols to run (default: all)")
    parser.add_argument(
        "--data", metavar="SETTINGS",
        help="comma-separated data settings among thesis4, thesis4+UN, cold10, cold10+UN (default: "
        "thesis4+UN,cold10); they replace the settings file's data section",
    )
    parser.add_argument("--partitions", type=int, metavar="K", help="K of the instance SPN (default: the settings')")
    parser.add_argument("--seed", type=int, default=0, help="seed of masks and noise")
    parser.add_argument(
        "--place-grid", nargs="?", const="default", metavar="YAML",
        help="also evaluate the place-grid SPN (settings: config/training/place_grid.yaml or YAML)",
    )
    parser.add_argument(
        "--classifier", nargs="?", const="default", metavar="YAML",
        help="instead of the protocols: the place classifier's likelihoods as evidence, classifier alone vs "
        "template model vs pairwise MRF (settings: config/training/place_classifier.yaml or YAML; "
        "default data setting thesis4+UN)",
    )
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the full report as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from topo_spn.errors import TopoSpnError
    from topo_spn.evaluation.data import DEFAULT_DATA_SETTINGS, data_settings
    from topo_spn.evaluation.output import format_reports, write_json
    from topo_spn.evaluation.protocols import PROTOCOLS
    from topo_spn.evaluation.runner import EvalSettings, evaluate_data_settings
    from topo_spn.models.registry import get_method
    from topo_spn.models.template.config import TrainingSettings, default_settings_path

    cold = args.cold or (Path(os.environ[COLD_ENV]) if os.environ.get(COLD_ENV) else None)
    if cold is None:
        print(f"eval: give --cold DIR (or set ${COLD_ENV})", file=sys.stderr)
        return 2
    if args.classifier is not None:
        return run_classifier(args, cold)
    try:
        data = data_settings(DEFAULT_DATA_SETTINGS if args.data is None else _names(args.data))
        training = TrainingSettings.from_yaml(args.config or default_settings_path())
        settings = EvalSettings(
            groups=_names(args.groups),
            protocols=PROTOCOLS if args.protocols is None else _names(args.protocols),
            partitions=args.partitions,
            seed=args.seed,
        )
        extra = {}
        if args.place_grid is not None:
            place_grid = get_method("place_grid")
            path = place_grid.default_settings_path() if args.place_grid == "default" else Path(args.place_grid)
            extra["place_grid"] = place_grid.read_settings(path).model
        reports = evaluate_data_settings(cold, data, training, settings, progress=not args.no_progress, extra=extra)
    except (OSError, TopoSpnError) as exc:
        print(f"eval: {exc}", file=sys.stderr)
        return 1
    print(format_reports(reports))
    if args.json is not None:
        write_json(reports, args.json)
        print(f"\neval: wrote {args.json}")
    return 0


def run_classifier(args: argparse.Namespace, cold: Path) -> int:
    """``--classifier``: the classifier-evidence protocol on every ``--data`` setting and ``--groups`` group."""
    import json

    from topo_spn.classifier.settings import ClassifierSettings
    from topo_spn.classifier.settings import default_settings_path as classifier_settings_path
    from topo_spn.errors import TopoSpnError
    from topo_spn.evaluation.classifier_protocol import (
        format_classifier_report,
        load_scanned_maps,
        run_classifier_evaluation,
    )
    from topo_spn.evaluation.data import data_settings
    from topo_spn.models.template.config import TrainingSettings, default_settings_path

    progress = not args.no_progress
    try:
        data = data_settings(("thesis4+UN",) if args.data is None else _names(args.data))
        training = TrainingSettings.from_yaml(args.config or default_settings_path())
        path = classifier_settings_path() if args.classifier == "default" else Path(args.classifier)
        classifier = ClassifierSettings.from_yaml(path).model
        reports = [
            run_classifier_evaluation(load_scanned_maps(cold, d, progress), training, classifier, _names(args.groups), d, progress)
            for d in data
        ]
    except (OSError, TopoSpnError) as exc:
        print(f"eval: {exc}", file=sys.stderr)
        return 1
    print("\n\n".join(format_classifier_report(r) for r in reports))
    if args.json is not None:
        args.json.write_text(json.dumps({r.data: r.to_json() for r in reports}, indent=2, allow_nan=True) + "\n")
        print(f"\neval: wrote {args.json}")
    return 0


def _names(text: str) -> tuple[str, ...]:
    """The names of a comma-separated option, empty ones left out."""
    return tuple(name for name in text.split(",") if name)
