"""``topo-spn train [BAGS...] [--cold DIR] --out MODEL [--method template|place_grid|place_classifier]``:
train a model (the template method by default, the place-grid SPN, or the place classifier).

Training maps come from sequence bags (``topo-spn import-cold`` or ``topo-spn synth``
output: a bag folder, or a folder searched recursively for bags) and/or straight from a
COLD data folder. Their raw labels are mapped with the settings file's category set; the
model (categories, templates, template SPNs, novelty calibration) is written to one file.
The place classifier learns from the occupancy grid around each labelled visited place
(a ray-cast scan), so it reads the whole sequences (grids included), not only their maps.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topo_spn.models.registry import method_names

PLACE_CLASSIFIER = "place_classifier"  # trained here, not registered: the classifier is no inference model


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train the template model (or another method) on labelled maps (bags and/or COLD)",
        description="Partition every training map, train one SPN per template and write the model file.",
    )
    parser.add_argument("bags", nargs="*", type=Path, metavar="BAGS", help="sequence bags, or folders holding bags")
    parser.add_argument("--cold", type=Path, metavar="DIR", help="also train on every map of this COLD data folder")
    parser.add_argument("--building", help="with --cold: only this building (a folder of DIR/topomaps, e.g. Stockholm)")
    parser.add_argument("--out", type=Path, required=True, metavar="MODEL", help="model file to write")
    parser.add_argument(
        "--classifier-novelty",
        action="store_true",
        help="template method: also calibrate the novelty of maps whose evidence is a place classifier's"
        " (one classifier per calibration fold, trained on the sequences' grids)",
    )
    parser.add_argument(
        "--method", choices=(*method_names(), PLACE_CLASSIFIER), default="template", help="which model to train"
    )
    parser.add_argument(
        "--config", type=Path, metavar="YAML",
        help="training settings (default: config/training/<method>.yaml)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def find_bags(paths: list[Path]) -> list[Path]:
    """Bag folders (holding metadata.yaml) among ``paths`` and below them, sorted per path."""
    bags: list[Path] = []
    for path in paths:
        if (path / "metadata.yaml").is_file():
            bags.append(path)
        elif path.is_dir():
            bags.extend(sorted(p.parent for p in path.rglob("metadata.yaml")))
        else:
            raise FileNotFoundError(f"{path}: not a bag or a folder")
    return bags


def out_problem(out: Path, inputs: list[Path]) -> str | None:
    """Why ``out`` cannot be the model file: a folder, or inside an input bag or data folder
    (``inputs``), which writing the model would destroy. Checked before any work."""
    if out.is_dir():
        return f"--out {out} is a directory; give a file path such as {out / 'model.tspn'}"
    target = out.resolve()
    for source in inputs:
        source = source.resolve()
        if target == source or source in target.parents:
            return f"--out {out} lies in the input {source}: writing the model would destroy it"
    return None


def run(args: argparse.Namespace) -> int:
    from topo_spn.data.bags import read_sequence_bag
    from topo_spn.data.cold import find_cold_sequences, iter_cold_sequences, load_cold_topo_map
    from topo_spn.errors import TopoSpnError
    from topo_spn.graph.categories import load_category_set
    from topo_spn.models.registry import TrainInputs, get_method

    try:
        bags = find_bags(args.bags)
    except FileNotFoundError as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 1
    if (problem := out_problem(args.out, [*bags, *([args.cold] if args.cold is not None else [])])) is not None:
        print(f"train: {problem}", file=sys.stderr)
        return 2
    if args.method == PLACE_CLASSIFIER:
        return train_place_classifier(args, bags)
    method = get_method(args.method)
    try:
        settings = method.read_settings(args.config or method.default_settings_path())
        category_set = load_category_set(settings.data.categories)
        soft_novelty = args.classifier_novelty and method.classifier_novelty
        sequences = None
        if soft_novelty:  # the classifiers need the grids: whole sequences
            sequences = [read_sequence_bag(bag) for bag in bags]
            if args.cold is not None:
                sequences += iter_cold_sequences(args.cold, args.building, progress=not args.no_progress)
            raw = [sequence.topo_map for sequence in sequences]
        else:
            raw = [read_sequence_bag(bag).topo_map for bag in bags]
            if args.cold is not None:
                raw += [load_cold_topo_map(files) for files in find_cold_sequences(args.cold, args.building)]
        if not raw:
            print("train: no training maps (give BAGS and/or --cold DIR)", file=sys.stderr)
            return 2
        maps = [category_set.apply(m, drop_unknown=settings.data.drop_unknown) for m in raw]
        model = method.train(TrainInputs(maps, category_set, not args.no_progress, sequences), settings.model)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        model.save(args.out)
    except (OSError, TopoSpnError) as exc:  # the package's errors, and the classifier's with --classifier-novelty
        print(f"train: {exc}", file=sys.stderr)
        return 1
    places = sum(len(m) for m in maps)
    print(f"train: {args.method} model on {len(maps)} maps, {places} places, categories {' '.join(model.categories)}")
    for line in method.describe(model):
        print(line)
    print(f"train: wrote {args.out}")
    return 0


def train_place_classifier(args: argparse.Namespace, bags: list[Path]) -> int:
    """``--method place_classifier``: scans of the labelled visited places of every sequence
    (bags, then COLD), one classifier trained on them (seeded by the settings' ``seed``),
    written with :func:`~topo_spn.classifier.save_place_classifier`."""
    from tqdm.auto import tqdm

    from topo_spn.classifier import PlaceClassifier, place_samples, save_place_classifier
    from topo_spn.classifier.settings import ClassifierSettings, default_settings_path
    from topo_spn.data.bags import read_sequence_bag
    from topo_spn.data.cold import iter_cold_sequences
    from topo_spn.errors import TopoSpnError
    from topo_spn.graph.categories import load_category_set

    progress = not args.no_progress
    try:
        settings = ClassifierSettings.from_yaml(args.config or default_settings_path())
        category_set = load_category_set(settings.data.categories)
        sequences = [read_sequence_bag(bag) for bag in tqdm(bags, desc="bags", unit="bag", disable=not progress)]
        if args.cold is not None:
            sequences += iter_cold_sequences(args.cold, args.building, progress=progress)
        if not sequences:
            print("train: no training maps (give BAGS and/or --cold DIR)", file=sys.stderr)
            return 2
        samples = place_samples(sequences, category_set, settings.model.scan, settings.data.drop_unknown)
        classifier = PlaceClassifier.train(samples, settings.model, category_set=category_set.name)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        save_place_classifier(args.out, classifier)
    except (OSError, TopoSpnError) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 1
    counts = " ".join(f"{c} {n}" for c, n in zip(classifier.categories, samples.class_counts().tolist()))
    print(f"train: place_classifier on {len(sequences)} sequences, {len(samples)} places ({counts})")
    print(f"  calibration temperature {classifier.temperature:.3f}")
    print(f"train: wrote {args.out}")
    return 0
