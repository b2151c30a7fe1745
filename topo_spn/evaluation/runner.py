"""Runs the evaluation: per split fold, train every method on the fold's training maps,
query its test maps with every protocol, and pool the outcomes over the folds of a group."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from tqdm.auto import tqdm

from topo_spn.evaluation.data import EvalMap
from topo_spn.evaluation.methods import BaselineMethod, PlaceMethod, TemplateMethod
from topo_spn.evaluation.metrics import Accuracy, auroc
from topo_spn.evaluation.protocols import (
    NOISE_LEVELS,
    PROTOCOLS,
    SWAPS,
    QueryBatch,
    noisy_evidence,
    random_mask,
    room_occlusion,
    swapped,
)
from topo_spn.evaluation.splits import Split, make_splits
from topo_spn.models.baselines import Majority, NeighbourVote, PairwiseMRF
from topo_spn.models.place_grid_model import PlaceGridConfig, PlaceGridModel
from topo_spn.models.template_config import TrainingSettings
from topo_spn.models.template_model import TemplateModel


class EvaluationError(ValueError):
    """Unknown protocol or unusable settings."""


@dataclass(frozen=True)
class EvalSettings:
    """What to run. ``partitions`` overrides the model's K (None: the config's)."""

    groups: tuple[str, ...] = ("cross-building", "floors")
    protocols: tuple[str, ...] = PROTOCOLS
    mask_fraction: float = 0.2
    mask_repeats: int = 10
    noise_repeats: int = 3
    partitions: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if unknown := sorted(set(self.protocols) - set(PROTOCOLS)):
            raise EvaluationError(f"unknown protocol(s) {unknown}; the protocols are {list(PROTOCOLS)}")


@dataclass
class Outcomes:
    """Raw outcomes, pooled over maps and folds: per (query key, method) the predictions and
    truths of scored places; per (swap key, method) the novelty scores of real and swapped maps."""

    predictions: dict[tuple[str, str], list[np.ndarray]] = field(default_factory=lambda: defaultdict(list))
    truths: dict[tuple[str, str], list[np.ndarray]] = field(default_factory=lambda: defaultdict(list))
    real: dict[tuple[str, str], list[float]] = field(default_factory=lambda: defaultdict(list))
    novel: dict[tuple[str, str], list[float]] = field(default_factory=lambda: defaultdict(list))

    def extend(self, other: Outcomes) -> None:
        for mine, theirs in ((self.predictions, other.predictions), (self.truths, other.truths),
                             (self.real, other.real), (self.novel, other.novel)):
            for key, values in theirs.items():
                mine[key].extend(values)

    def summary(self, categories: tuple[str, ...]) -> dict[str, dict[str, dict]]:
        """{query key: {method: Accuracy dict}} and {"novelty <a>-<b>": {method: {"auroc": ...}}}."""
        out: dict[str, dict[str, dict]] = defaultdict(dict)
        for (key, method), preds in self.predictions.items():
            acc = Accuracy.of(np.concatenate(preds), np.concatenate(self.truths[(key, method)]), categories)
            out[key][method] = acc.to_dict()
        for (key, method), real in self.real.items():
            novel = self.novel[(key, method)]
            out[key][method] = {"auroc": auroc(np.array(real), np.array(novel)), "maps": len(real)}
        return dict(out)


@dataclass(frozen=True)
class EvaluationReport:
    categories: tuple[str, ...]
    settings: dict
    groups: dict[str, dict[str, dict[str, dict]]]
    folds: dict[str, dict[str, dict[str, dict]]]
    training: dict[str, dict]

    def to_json(self) -> dict:
        return {
            "categories": list(self.categories),
            "settings": self.settings,
            "groups": self.groups,
            "folds": self.folds,
            "training": self.training,
        }


def train_methods(
    split: Split, training: TrainingSettings, progress: bool, place_grid: PlaceGridConfig | None = None
) -> list[PlaceMethod]:
    """The template model (prior-mixed marginals, exact posterior marginals, MPE), the three
    baselines and, with ``place_grid``, the place-grid SPN, fitted on ``split.train``."""
    maps = [m.topo_map for m in split.train]
    categories = split.train[0].categories
    # novelty is scored from raw log-likelihoods (AUROC needs only their order): no calibration models
    config = replace(training.model, calibration_folds=0)
    model = TemplateModel.train(maps, config, category_set=training.data.categories, progress=progress)
    methods: list[PlaceMethod] = [
        TemplateMethod(model, mixing="prior"),
        TemplateMethod(model, mixing="posterior"),
        TemplateMethod(model, mpe=True),
        *(BaselineMethod(cls.fit(maps, categories)) for cls in (Majority, NeighbourVote, PairwiseMRF)),
    ]
    if place_grid is not None:
        methods.append(BaselineMethod(PlaceGridModel.train(maps, place_grid, category_set=training.data.categories)))
    return methods


def _record(outcomes: Outcomes, key: str, methods: Sequence[PlaceMethod], m: EvalMap, batch: QueryBatch) -> None:
    truth = np.broadcast_to(m.truth, batch.scored.shape)[batch.scored]
    for method in methods:
        outcomes.predictions[(key, method.name)].append(method.predict(m.topo_map, batch.lam)[batch.scored])
        outcomes.truths[(key, method.name)].append(truth)


def _one_per_model(methods: Sequence[PlaceMethod]) -> list[PlaceMethod]:
    """The first method of each model: novelty is the model's likelihood, so the variants of
    one model (mixings, MPE) share it."""
    seen: set[int] = set()
    first = []
    for method in methods:
        if id(method.model) not in seen:
            seen.add(id(method.model))
            first.append(method)
    return first


def evaluate_fold(split: Split, methods: Sequence[PlaceMethod], settings: EvalSettings, progress: bool = False) -> Outcomes:
    """Every protocol of ``settings`` on every test map of ``split``."""
    rng = np.random.default_rng(settings.seed)
    outcomes = Outcomes()
    categories = split.test[0].categories
    novelty_methods = _one_per_model(methods)
    for m in tqdm(split.test, desc=f"evaluating {split.name}", unit="map", disable=not progress):
        if "random_mask" in settings.protocols:
            _record(outcomes, "random_mask", methods, m, random_mask(m, rng, settings.mask_fraction, settings.mask_repeats))
        if "rooms" in settings.protocols:
            _record(outcomes, "rooms", methods, m, room_occlusion(m, rng))
        if "noisy" in settings.protocols:
            for level in NOISE_LEVELS:
                _record(outcomes, f"noisy {level.name}", methods, m, noisy_evidence(m, rng, level, repeats=settings.noise_repeats))
        if "novelty" in settings.protocols:
            for a, b in SWAPS:
                ia, ib = categories.index(a), categories.index(b)
                if not (np.any(m.truth == ia) and np.any(m.truth == ib)):
                    continue  # swapping a class that is absent changes nothing
                labellings = np.stack([m.truth, swapped(m.truth, ia, ib)])
                for method in novelty_methods:
                    real, novel = method.novelty(m.topo_map, labellings)
                    outcomes.real[(f"novelty {a}<->{b}", method.name)].append(float(real))
                    outcomes.novel[(f"novelty {a}<->{b}", method.name)].append(float(novel))
    return outcomes


def run_evaluation(
    maps: Sequence[EvalMap],
    training: TrainingSettings,
    settings: EvalSettings,
    progress: bool = True,
    place_grid: PlaceGridConfig | None = None,
) -> EvaluationReport:
    """Train and evaluate on every fold of every split group (the place-grid SPN too when
    ``place_grid`` is given); pool outcomes per group."""
    if settings.partitions is not None:
        k, attempts = settings.partitions, training.model.attempts
        model = replace(training.model, partitions=k, attempts=None if attempts is None else max(attempts, k))
        training = replace(training, model=model)
    categories = maps[0].categories
    groups, folds, history = {}, {}, {}
    for group in settings.groups:
        pooled = Outcomes()
        for split in make_splits(group, maps):
            methods = train_methods(split, training, progress, place_grid)
            outcomes = evaluate_fold(split, methods, settings, progress)
            folds[split.name] = outcomes.summary(categories)
            template = next(m for m in methods if isinstance(m, TemplateMethod))
            history[split.name] = {name: h[-1] for name, h in template.model.history.items()}
            pooled.extend(outcomes)
        groups[group] = pooled.summary(categories)
    return EvaluationReport(
        categories=categories,
        settings={"evaluation": asdict(settings), "model": training.model.to_dict(), "data": asdict(training.data)},
        groups=groups,
        folds=folds,
        training=history,
    )
