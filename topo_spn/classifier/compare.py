"""Cross-building comparison of classifier settings on COLD (issue 14's measurement).

    python -m topo_spn.classifier.compare --cold ../shared/data/cold --categories thesis4

Trains every setting of :data:`CANDIDATES` on one building's labelled places and scores it
on the other's (both directions), printing accuracy, macro accuracy, per-class recall, NLL
and ECE. The buildings differ in room sizes and in what their annotators called unknown,
so this, not a split within a building, is what a robot in a new building gets.

It also holds out each floor of a building in turn (trained on the building's other
floors), because the scale augmentation trades one protocol for the other: scans scaled over
a wider range transfer better between COLD's two buildings and lose the sizes that tell the
rooms apart within one building.

Results (thesis4 with UN kept; accuracy / macro accuracy / NLL / ECE; Stockholm -> Freiburg,
then Freiburg -> Stockholm; majority class .48 and .42):

    logistic          .70 / .42 / 0.82 / .07    .52 / .41 / 1.51 / .22
    logistic+scales   .69 / .44 / 0.86 / .06    .58 / .47 / 1.32 / .18
    mlp               .67 / .41 / 1.01 / .15    .56 / .47 / 1.47 / .19
    mlp+scales        .67 / .43 / 1.01 / .13    .60 / .51 / 1.16 / .17   (0.8-1.25, the default)
    mlp+wide scales   .68 / .45 / 1.05 / .09    .63 / .53 / 1.06 / .13   (0.6-2)

Floors held out (accuracy / macro, Stockholm then Freiburg): the default .74 / .72 and
.82 / .62, the wide scales .70 / .67 and .79 / .58, the unscaled MLP .79 / .76 and .85 / .66.
Scored on 16 synthetic floors (``--synthetic-floors``), trained on both buildings: the
default .51, the wide scales .47, the unscaled MLP .56. So the wide scales' gain holds only
between the buildings, and the default keeps 0.8-1.25.

Within a building the features do tell the classes apart; across buildings the buildings
disagree. Freiburg's one-person offices are larger than Stockholm's two-person ones
(median free area seen 19.9 against 15.9 m^2), so 1PO is never recognised across
buildings; Stockholm calls a corridor-shaped printer area and its labs and kitchens
unknown, Freiburg its bathrooms, stairs and a printer room, so rooms and UN are confused in
both directions.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

import numpy as np

from topo_spn.classifier.evaluation import ClassifierScores, score_classifier
from topo_spn.classifier.model import ClassifierConfig, PlaceClassifier
from topo_spn.classifier.samples import PlaceSamples, place_samples
from topo_spn.data.cold import cold_buildings, iter_cold_sequences
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set

CANDIDATES: dict[str, ClassifierConfig] = {
    "logistic": ClassifierConfig(kind="logistic", scales=(1.0,)),
    "logistic+scales": ClassifierConfig(kind="logistic"),
    "mlp": ClassifierConfig(kind="mlp", scales=(1.0,)),
    "mlp+scales": ClassifierConfig(),  # the default
    "mlp+wide scales": ClassifierConfig(scales=(0.6, 0.75, 0.9, 1.0, 1.2, 1.5, 2.0)),
}


def cold_samples(cold_dir: str, category_set: str) -> dict[str, PlaceSamples]:
    """The labelled visited places of each COLD building, unknown class kept."""
    categories = load_category_set(category_set)
    return {b: place_samples(iter_cold_sequences(cold_dir, b, progress=False), categories) for b in cold_buildings(cold_dir)}


def train_per_building(
    samples: dict[str, PlaceSamples], candidates: dict[str, ClassifierConfig]
) -> dict[tuple[str, str], PlaceClassifier]:
    """A classifier per (candidate, building), trained on that building's samples: trained
    once, scored on every other building and on other floors."""
    return {
        (name, building): PlaceClassifier.train(train, config)
        for name, config in candidates.items()
        for building, train in samples.items()
    }


def cross_building(
    samples: dict[str, PlaceSamples], classifiers: dict[tuple[str, str], PlaceClassifier]
) -> dict[tuple[str, str], ClassifierScores]:
    """Scores keyed by (candidate, "<train building> -> <test building>") of
    :func:`train_per_building`'s classifiers."""
    return {
        (name, f"{train} -> {test}"): score_classifier(classifier, samples[test])
        for (name, train), classifier in classifiers.items()
        for test in samples
        if test != train
    }


def floors_held_out(
    samples: dict[str, PlaceSamples], candidates: dict[str, ClassifierConfig]
) -> dict[tuple[str, str], ClassifierScores]:
    """Scores keyed by (candidate, "<building> floors held out"): each floor of a building of
    several floors scored by a classifier trained on its other floors, pooled over the floors."""
    scores = {}
    for name, config in candidates.items():
        for building, building_samples in samples.items():
            floors = np.unique(building_samples.groups)
            if len(floors) < 2:
                continue
            posteriors, labels = [], []
            for floor in floors:
                held_out = building_samples.groups == floor
                classifier = PlaceClassifier.train(building_samples.subset(~held_out), config)
                posteriors.append(classifier.posteriors(building_samples.scans.subset(held_out)))
                labels.append(building_samples.labels[held_out])
            scores[name, f"{building} floors held out"] = ClassifierScores.of(
                np.concatenate(posteriors), np.concatenate(labels), building_samples.categories
            )
    return scores


def other_floors(
    samples: dict[str, PlaceSamples],
    candidates: dict[str, ClassifierConfig],
    classifiers: dict[tuple[str, str], PlaceClassifier],
    target: PlaceSamples,
    target_name: str,
) -> dict[tuple[str, str], ClassifierScores]:
    """Scores keyed by (candidate, "<building> -> <target_name>") on ``target``, floors of
    another kind (synthetic ones), of :func:`train_per_building`'s classifiers and of one per
    candidate trained on all buildings together ("all buildings"): a check on a setting
    chosen between the buildings."""
    joined = PlaceSamples.concatenate(samples.values()) if len(samples) > 1 else None
    scores = {}
    for name, config in candidates.items():
        trained = {building: classifiers[name, building] for building in samples}
        if joined is not None:
            trained["all buildings"] = PlaceClassifier.train(joined, config)
        for building, classifier in trained.items():
            scores[name, f"{building} -> {target_name}"] = score_classifier(classifier, target)
    return scores


def format_scores(scores: dict[tuple[str, str], ClassifierScores]) -> str:
    lines = []
    for (name, direction), s in scores.items():
        recall = " ".join(f"{c} {r:.2f}" for c, r in s.accuracy.per_class.items() if not np.isnan(r))
        lines.append(
            f"{name:17s} {direction:40s} acc {s.accuracy.overall:.3f} macro {s.accuracy.macro:.3f} "
            f"NLL {s.nll:.3f} ECE {s.ece:.3f} | {recall}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cold", required=True, help="the COLD data folder (holding topomaps/)")
    parser.add_argument("--categories", default="thesis4", help="category set (UN is kept as a class)")
    parser.add_argument(
        "--synthetic-floors", type=int, default=16,
        help="also score classifiers trained on COLD on this many synthetic floors (seed 21; 0: skip)",
    )
    parser.add_argument("--json", help="also write the scores to this JSON file")
    args = parser.parse_args(argv)
    samples = cold_samples(args.cold, args.categories)
    classifiers = train_per_building(samples, CANDIDATES)
    scores = cross_building(samples, classifiers) | floors_held_out(samples, CANDIDATES)
    if args.synthetic_floors > 0:
        synthetic = place_samples(generate_floors(args.synthetic_floors, seed=21), load_category_set(args.categories))
        scores |= other_floors(samples, CANDIDATES, classifiers, synthetic, f"{args.synthetic_floors} synthetic floors")
    print(format_scores(scores))
    if args.json:
        with open(args.json, "w") as file:
            json.dump({f"{n} | {d}": s.to_dict() for (n, d), s in scores.items()}, file, indent=1)


if __name__ == "__main__":
    main()
