"""Cross-building comparison of classifier settings on COLD (issue 14's measurement).

    python -m topo_spn.classifier.compare --cold ../shared/data/cold --categories thesis4

Trains every setting of :data:`CANDIDATES` on one building's labelled places and scores it
on the other's (both directions), printing accuracy, macro accuracy, per-class recall, NLL
and ECE. The buildings differ in room sizes and in what their annotators called unknown,
so this, not a split within a building, is what a robot in a new building gets.

Results (thesis4 with UN kept; accuracy / macro accuracy / NLL / ECE; Stockholm -> Freiburg,
then Freiburg -> Stockholm; majority class .48 and .42):

    logistic          .70 / .42 / 0.82 / .07    .52 / .41 / 1.51 / .22
    logistic+scales   .69 / .44 / 0.86 / .06    .58 / .47 / 1.32 / .18
    mlp               .67 / .41 / 1.01 / .15    .56 / .47 / 1.47 / .19
    mlp+scales        .67 / .43 / 1.01 / .13    .60 / .51 / 1.16 / .17   (the default)

Within a building (held-out floors) the default reaches .74 (Stockholm) and .82 (Freiburg):
the features do tell the classes apart, the buildings disagree. Freiburg's one-person
offices are larger than Stockholm's two-person ones (median free area seen 19.9 against
15.9 m^2), so 1PO is never recognised across buildings; Stockholm calls a corridor-shaped
printer area and its labs and kitchens unknown, Freiburg its bathrooms, stairs and a
printer room, so rooms and UN are confused in both directions.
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
from topo_spn.graph.categories import load_category_set

CANDIDATES: dict[str, ClassifierConfig] = {
    "logistic": ClassifierConfig(kind="logistic", scales=(1.0,)),
    "logistic+scales": ClassifierConfig(kind="logistic"),
    "mlp": ClassifierConfig(kind="mlp", scales=(1.0,)),
    "mlp+scales": ClassifierConfig(),  # the default
}


def cold_samples(cold_dir: str, category_set: str) -> dict[str, PlaceSamples]:
    """The labelled visited places of each COLD building, unknown class kept."""
    categories = load_category_set(category_set)
    return {b: place_samples(iter_cold_sequences(cold_dir, b, progress=False), categories) for b in cold_buildings(cold_dir)}


def cross_building(
    samples: dict[str, PlaceSamples], candidates: dict[str, ClassifierConfig]
) -> dict[tuple[str, str], ClassifierScores]:
    """Scores keyed by (candidate, "<train building> -> <test building>")."""
    scores = {}
    for name, config in candidates.items():
        for train, test in ((a, b) for a in samples for b in samples if a != b):
            classifier = PlaceClassifier.train(samples[train], config)
            scores[name, f"{train} -> {test}"] = score_classifier(classifier, samples[test])
    return scores


def format_scores(scores: dict[tuple[str, str], ClassifierScores]) -> str:
    lines = []
    for (name, direction), s in scores.items():
        recall = " ".join(f"{c} {r:.2f}" for c, r in s.accuracy.per_class.items() if not np.isnan(r))
        lines.append(
            f"{name:16s} {direction:22s} acc {s.accuracy.overall:.3f} macro {s.accuracy.macro:.3f} "
            f"NLL {s.nll:.3f} ECE {s.ece:.3f} | {recall}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cold", required=True, help="the COLD data folder (holding topomaps/)")
    parser.add_argument("--categories", default="thesis4", help="category set (UN is kept as a class)")
    parser.add_argument("--json", help="also write the scores to this JSON file")
    args = parser.parse_args(argv)
    scores = cross_building(cold_samples(args.cold, args.categories), CANDIDATES)
    print(format_scores(scores))
    if args.json:
        with open(args.json, "w") as file:
            json.dump({f"{n} | {d}": s.to_dict() for (n, d), s in scores.items()}, file, indent=1)


if __name__ == "__main__":
    main()
