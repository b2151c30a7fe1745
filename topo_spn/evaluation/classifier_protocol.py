"""Classifier evidence: what a robot without annotations gets from the place classifier
alone, from the template model fed with it, and from the pairwise MRF fed with it.

On every test map each visited place (one the robot stood at, not a placeholder) gets the
classifier's likelihoods P(scan | category) as its evidence; placeholders and no place else
get any (rows of ones), no category is observed. Every labelled place is scored, and the
visited ones once more on their own (placeholders have no evidence of their own, so there
the classifier alone can only say its training prior's majority class):

* ``classifier``: likelihood x the classifier's training prior, normalised (its posterior;
  the floor of the likelihoods aside);
* ``template (map BP)``: the template model's default beliefs with that evidence;
* ``template (prior mix)``: the same model's instance SPN, the thesis' mixture over its K
  partitions with their exact marginals averaged (``beliefs: partitions``, ``mixing:
  prior``). Context reaches a place only from its own template occurrences, so no loop of
  soft evidence feeds back on itself: with the classifier's evidence it is the better
  calibrated of the two (README, "Place classifier");
* ``pairwise MRF``: the pairwise MRF baseline's marginals with the same evidence.

Per split fold (:mod:`.splits`) the classifier, the template model and the MRF are trained
on the fold's training maps only; the scores are the classifier package's (accuracy, macro
accuracy, per-class recall, NLL, 10-bin ECE), per fold and pooled per split group.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from topo_spn.classifier import ClassifierConfig, PlaceClassifier, cast_scans, place_samples
from topo_spn.classifier.evaluation import ClassifierScores
from topo_spn.data.sequence import Sequence as Recording
from topo_spn.data.cold import iter_cold_sequences
from topo_spn.evaluation.data import DataSetting, EvalMap
from topo_spn.evaluation.errors import EvaluationError
from topo_spn.evaluation.output import score_cell
from topo_spn.evaluation.runner import in_data_setting
from topo_spn.evaluation.splits import Split, make_splits
from topo_spn.graph.categories import load_category_set
from topo_spn.models.baselines import PairwiseMRF
from topo_spn.models.template.config import TrainingSettings
from topo_spn.models.template.model import TemplateModel

METHODS = ("classifier", "template (map BP)", "template (prior mix)", "pairwise MRF")
SUBSETS = ("all labelled", "visited")


@dataclass(frozen=True)
class ScannedMap:
    """An evaluation map with the recorded sequence it comes from: the sequence's grid is
    where the classifier's scans are cast, its map says which places were visited."""

    eval_map: EvalMap
    sequence: Recording

    @property
    def visited(self) -> np.ndarray:
        """[N] bool (evaluation map order): the places that are no placeholder in the sequence."""
        places = self.sequence.topo_map.places
        ids = self.eval_map.topo_map.arrays().ids.tolist()
        return np.array([not places[pid].placeholder for pid in ids], dtype=bool)


def load_scanned_maps(cold_root: str | Path, data: DataSetting, progress: bool = True) -> list[ScannedMap]:
    """Every COLD sequence under ``cold_root`` in the data setting ``data``, with its grid."""
    sequences = {s.name: s for s in iter_cold_sequences(cold_root, progress=progress)}
    return [ScannedMap(m, sequences[m.name]) for m in data.load(cold_root)]


def classifier_evidence(classifier: PlaceClassifier, m: ScannedMap) -> np.ndarray:
    """[N, C] evidence of one map: the classifier's likelihoods at visited places, ones elsewhere."""
    if classifier.categories != m.eval_map.categories:
        raise EvaluationError(
            f"classifier categories {list(classifier.categories)}, "
            f"map {m.eval_map.name!r} has {list(m.eval_map.categories)}"
        )
    visited = m.visited
    lam = np.ones((visited.size, len(classifier.categories)))
    positions = m.eval_map.topo_map.arrays().positions[visited]
    lam[visited] = classifier.likelihoods(cast_scans(m.sequence.grid, positions, classifier.config.scan))
    return lam


def classifier_posteriors(classifier: PlaceClassifier, lam: np.ndarray) -> np.ndarray:
    """[N, C] the classifier alone: evidence x training prior, normalised per place."""
    joint = lam * classifier.prior
    return joint / joint.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class FoldModels:
    """What one fold trains on its training maps."""

    classifier: PlaceClassifier
    template: TemplateModel
    mrf: PairwiseMRF

    @classmethod
    def train(
        cls, train: Sequence[ScannedMap], training: TrainingSettings, classifier: ClassifierConfig, progress: bool
    ) -> FoldModels:
        """``training`` must be in the maps' data setting (:func:`~topo_spn.evaluation.runner.in_data_setting`)."""
        data = training.data
        samples = place_samples([m.sequence for m in train], load_category_set(data.categories), classifier.scan,
                                data.drop_unknown)
        maps = [m.eval_map.topo_map for m in train]
        # no novelty is scored here: no calibration models
        config = replace(training.model, calibration_folds=0)
        template = TemplateModel.train(maps, config, category_set=data.categories, progress=progress)
        return cls(
            PlaceClassifier.train(samples, classifier, category_set=data.categories),
            template,
            PairwiseMRF.fit(maps, train[0].eval_map.categories),
        )

    def posteriors(self, m: ScannedMap) -> dict[str, np.ndarray]:
        """Each method's [N, C] beliefs on ``m`` with the classifier's evidence."""
        lam = classifier_evidence(self.classifier, m)
        topo_map = m.eval_map.topo_map
        return {
            "classifier": classifier_posteriors(self.classifier, lam),
            "template (map BP)": self.template.infer(topo_map, evidence=lam).marginals,
            "template (prior mix)": self.template.infer(topo_map, evidence=lam, beliefs="partitions", mixing="prior").marginals,
            "pairwise MRF": self.mrf.marginals(topo_map, lam[None])[0],
        }


@dataclass
class Pooled:
    """Beliefs and truths of scored places per (method, subset), pooled over maps (and folds)."""

    beliefs: dict[tuple[str, str], list[np.ndarray]] = field(default_factory=lambda: defaultdict(list))
    truths: dict[tuple[str, str], list[np.ndarray]] = field(default_factory=lambda: defaultdict(list))

    def add(self, m: ScannedMap, posteriors: dict[str, np.ndarray]) -> None:
        labelled = m.eval_map.truth >= 0
        for subset, mask in zip(SUBSETS, (labelled, labelled & m.visited)):
            for method, beliefs in posteriors.items():
                self.beliefs[method, subset].append(beliefs[mask])
                self.truths[method, subset].append(m.eval_map.truth[mask])

    def extend(self, other: Pooled) -> None:
        for key in other.beliefs:
            self.beliefs[key].extend(other.beliefs[key])
            self.truths[key].extend(other.truths[key])

    def scores(self, categories: tuple[str, ...]) -> dict[str, dict[str, ClassifierScores]]:
        """{subset: {method: scores}}."""
        out: dict[str, dict[str, ClassifierScores]] = defaultdict(dict)
        for (method, subset), beliefs in self.beliefs.items():
            truth = np.concatenate(self.truths[method, subset])
            out[subset][method] = ClassifierScores.of(np.concatenate(beliefs), truth, categories)
        return dict(out)


def evaluate_classifier_fold(split: Split, maps: dict[str, ScannedMap], training: TrainingSettings,
                  classifier: ClassifierConfig, progress: bool = False) -> Pooled:
    """Train on ``split.train``, score every test map (``maps`` by evaluation map name)."""
    models = FoldModels.train([maps[m.name] for m in split.train], training, classifier, progress)
    pooled = Pooled()
    for m in tqdm(split.test, desc=f"classifier evidence {split.name}", unit="map", disable=not progress):
        pooled.add(maps[m.name], models.posteriors(maps[m.name]))
    return pooled


@dataclass(frozen=True)
class ClassifierReport:
    """Scores {subset: {method: scores}} per split group (pooled) and per fold."""

    data: str
    categories: tuple[str, ...]
    groups: dict[str, dict[str, dict[str, ClassifierScores]]]
    folds: dict[str, dict[str, dict[str, ClassifierScores]]]

    def to_json(self) -> dict:
        def section(scores: dict[str, dict[str, dict[str, ClassifierScores]]]) -> dict:
            return {k: {s: {m: v.to_dict() for m, v in by.items()} for s, by in d.items()} for k, d in scores.items()}

        return {"data": self.data, "categories": list(self.categories), "groups": section(self.groups),
                "folds": section(self.folds)}


def run_classifier_evaluation(
    maps: Sequence[ScannedMap],
    training: TrainingSettings,
    classifier: ClassifierConfig,
    groups: Sequence[str] = ("cross-building",),
    data: DataSetting | None = None,
    progress: bool = True,
) -> ClassifierReport:
    """Every fold of every split group. With ``data`` the maps are in that data setting,
    which replaces the data section of ``training``; without, they are in ``training.data``'s."""
    eval_maps = [m.eval_map for m in maps]
    if data is not None:
        training = in_data_setting(eval_maps, training, data)
    by_name = {m.eval_map.name: m for m in maps}
    categories = eval_maps[0].categories
    pooled_groups, folds = {}, {}
    for group in groups:
        pooled = Pooled()
        for split in make_splits(group, eval_maps):
            outcome = evaluate_classifier_fold(split, by_name, training, classifier, progress)
            folds[split.name] = outcome.scores(categories)
            pooled.extend(outcome)
        pooled_groups[group] = pooled.scores(categories)
    return ClassifierReport("" if data is None else data.name, categories, pooled_groups, folds)


def format_classifier_report(report: ClassifierReport) -> str:
    """One table per (fold or group, subset): accuracy, macro, NLL, ECE and per-class recall."""
    lines: list[str] = []
    sections = [*((f"fold {k}", v) for k, v in report.folds.items()),
                *((f"group {k}", v) for k, v in report.groups.items())]
    for title, subsets in sections:
        for subset, methods in subsets.items():
            lines.append(f"\n{report.data or 'maps'} | {title} | classifier evidence, {subset} places")
            lines.append(f"{'method':20s} {'acc':>6s} {'macro':>6s} {'NLL':>6s} {'ECE':>6s}  "
                         + " ".join(f"{c:>6s}" for c in report.categories))
            for method, s in methods.items():
                recall = " ".join(f"{score_cell(s.accuracy.per_class[c]):>6s}" for c in report.categories)
                lines.append(f"{method:20s} {s.accuracy.overall:6.3f} {s.accuracy.macro:6.3f} {s.nll:6.3f} "
                             f"{s.ece:6.3f}  {recall}")
            counts = next(iter(methods.values())).accuracy.counts
            per_class = " ".join(f"{counts[c]:>6d}" for c in report.categories)
            lines.append(f"{'(places)':20s} {sum(counts.values()):6d} {'':27s}{per_class}")
    return "\n".join(lines).lstrip("\n")
