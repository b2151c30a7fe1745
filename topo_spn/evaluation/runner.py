"""Runs the evaluation: per split fold, train every method on the fold's training maps,
query its test maps with every protocol, and pool the outcomes over the folds of a group;
once per data setting (how the COLD maps are given: classes, unknown places, components)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from topo_spn.evaluation.ceiling import neighbour_set_oracle
from topo_spn.evaluation.data import DataSetting, EvalMap
from topo_spn.evaluation.errors import EvaluationError
from topo_spn.evaluation.methods import BaselineMethod, PlaceMethod, TemplateMethod, registered_methods
from topo_spn.evaluation.metrics import Accuracy, auroc
from topo_spn.evaluation.protocols import (
    GRAPHSPN_LEVELS,
    NOISE_LEVELS,
    PROTOCOLS,
    SWAPS,
    QueryBatch,
    ball_occlusion,
    graphspn_noisy_evidence,
    noisy_evidence,
    random_mask,
    room_occlusion,
    swapped,
)
from topo_spn.evaluation.splits import Split, make_splits
from topo_spn.graph.categories import load_category_set
from topo_spn.models.baselines import Majority, NeighbourVote, PairwiseMRF
from topo_spn.models.place_grid.model import PlaceGridConfig
from topo_spn.models.registry import TrainInputs, get_method
from topo_spn.models.template.config import DataSettings, TrainingSettings
from topo_spn.models.template.model import TemplateModel


@dataclass(frozen=True)
class EvalSettings:
    """What to run. ``mask_fraction`` is the share of places that ``random_mask`` and
    ``ball`` hide; the ``*_repeats`` are queries per test map (per noise level for ``noisy``
    and ``graphspn_noisy``). ``partitions`` overrides the model's K (None: the config's)."""

    groups: tuple[str, ...] = ("cross-building", "floors")
    protocols: tuple[str, ...] = PROTOCOLS
    mask_fraction: float = 0.2
    mask_repeats: int = 10
    noise_repeats: int = 3
    ball_repeats: int = 5
    graphspn_repeats: int = 3
    partitions: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if unknown := sorted(set(self.protocols) - set(PROTOCOLS)):
            raise EvaluationError(f"unknown protocol(s) {unknown}; the protocols are {list(PROTOCOLS)}")
        repeats = ("mask_repeats", "noise_repeats", "ball_repeats", "graphspn_repeats")
        if bad := [f"{name}={getattr(self, name)}" for name in repeats if getattr(self, name) < 1]:
            raise EvaluationError(f"repeats must be at least 1: {', '.join(bad)}")
        if not 0 < self.mask_fraction <= 1:
            raise EvaluationError(f"mask_fraction must be in (0, 1], got {self.mask_fraction}")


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
    """The outcome of one data setting: ``groups`` / ``folds`` hold
    {query key: {method: metrics}} per split group / fold; ``data`` names the data setting
    ("" for maps given without one); ``ceilings`` the neighbour-set oracle's accuracy per
    building (:mod:`topo_spn.evaluation.ceiling`)."""

    categories: tuple[str, ...]
    settings: dict
    groups: dict[str, dict[str, dict[str, dict]]]
    folds: dict[str, dict[str, dict[str, dict]]]
    training: dict[str, dict]
    data: str = ""
    ceilings: dict[str, dict] = field(default_factory=dict)  # per building: neighbour-set oracle accuracy

    def to_json(self) -> dict:
        return {
            "data": self.data,
            "ceilings": self.ceilings,
            "categories": list(self.categories),
            "settings": self.settings,
            "groups": self.groups,
            "folds": self.folds,
            "training": self.training,
        }


def train_methods(
    split: Split, training: TrainingSettings, progress: bool, extra: Mapping[str, Any] | None = None
) -> list[PlaceMethod]:
    """The template model as its registry entry wraps it (map-wide BP beliefs, prior-mixed
    and exact posterior marginals of the instance SPN, MPE), the three baselines and the
    ``extra`` registered methods (method name -> its model settings), fitted on ``split.train``.
    The extra methods train without progress bars: the fold's evaluation bar follows."""
    maps = [m.topo_map for m in split.train]
    categories = split.train[0].categories
    # novelty is scored from raw log-likelihoods (AUROC needs only their order): no calibration models
    config = replace(training.model, calibration_folds=0)
    model = TemplateModel.train(maps, config, category_set=training.data.categories, progress=progress)
    methods: list[PlaceMethod] = [
        *get_method("template").evaluation(model),
        *(BaselineMethod(cls.fit(maps, categories)) for cls in (Majority, NeighbourVote, PairwiseMRF)),
    ]
    if extra:
        inputs = TrainInputs(maps, load_category_set(training.data.categories), progress=False)
        for name, method_config in extra.items():
            methods.extend(registered_methods(name, inputs, method_config))
    return methods


def _record(outcomes: Outcomes, key: str, methods: Sequence[PlaceMethod], m: EvalMap, batch: QueryBatch) -> None:
    """Each method's predictions of the scored places under ``key``, and of the corrupted
    ones (where the batch marks them) under ``"<key> corrupted"``, from one prediction."""
    masks = {key: batch.scored}
    if batch.corrupted is not None:
        masks[f"{key} corrupted"] = batch.scored & batch.corrupted
    truth = np.broadcast_to(m.truth, batch.scored.shape)
    for method in methods:
        predicted = method.predict(m.topo_map, batch.lam)
        for name, mask in masks.items():
            outcomes.predictions[(name, method.name)].append(predicted[mask])
            outcomes.truths[(name, method.name)].append(truth[mask])


def _one_per_measure(methods: Sequence[PlaceMethod]) -> list[PlaceMethod]:
    """The first method of each (model, novelty measure): the variants of one model that
    score novelty alike (e.g. its partition mixings and MPE, all by log S) share it."""
    seen: set[tuple[int, str]] = set()
    first = []
    for method in methods:
        key = (id(method.model), method.novelty_measure)
        if key not in seen:
            seen.add(key)
            first.append(method)
    return first


def evaluate_fold(split: Split, methods: Sequence[PlaceMethod], settings: EvalSettings, progress: bool = False) -> Outcomes:
    """Every protocol of ``settings`` on every test map of ``split``."""
    rng = np.random.default_rng(settings.seed)
    outcomes = Outcomes()
    categories = split.test[0].categories
    novelty_methods = _one_per_measure(methods)
    for m in tqdm(split.test, desc=f"evaluating {split.name}", unit="map", disable=not progress):
        if "random_mask" in settings.protocols:
            _record(outcomes, "random_mask", methods, m, random_mask(m, rng, settings.mask_fraction, settings.mask_repeats))
        if "rooms" in settings.protocols:
            _record(outcomes, "rooms", methods, m, room_occlusion(m, rng))
        if "noisy" in settings.protocols:
            for level in NOISE_LEVELS:
                _record(outcomes, f"noisy {level.name}", methods, m, noisy_evidence(m, rng, level, repeats=settings.noise_repeats))
        # after the older protocols, so that their random draws stay what they were
        if "ball" in settings.protocols:
            _record(outcomes, "ball", methods, m, ball_occlusion(m, rng, settings.mask_fraction, settings.ball_repeats))
        if "graphspn_noisy" in settings.protocols:
            for graphspn_level in GRAPHSPN_LEVELS:
                batch = graphspn_noisy_evidence(m, rng, graphspn_level, repeats=settings.graphspn_repeats)
                _record(outcomes, f"graphspn_noisy {graphspn_level.name}", methods, m, batch)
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


def in_data_setting(maps: Sequence[EvalMap], training: TrainingSettings, data: DataSetting) -> TrainingSettings:
    """``training`` with the data section of ``data`` (the models learn its category set),
    once the maps are checked to be in that setting's categories."""
    expected = load_category_set(data.categories).categories(data.drop_unknown)
    if maps[0].categories != expected:
        raise EvaluationError(
            f"data setting {data.name!r} has categories {list(expected)}, the maps {list(maps[0].categories)}"
        )
    return replace(training, data=DataSettings(data.categories, data.drop_unknown))


def run_evaluation(
    maps: Sequence[EvalMap],
    training: TrainingSettings,
    settings: EvalSettings,
    progress: bool = True,
    place_grid: PlaceGridConfig | None = None,
    data: DataSetting | None = None,
    extra: Mapping[str, Any] | None = None,
) -> EvaluationReport:
    """Train and evaluate on every fold of every split group (the ``extra`` registered
    methods too: method name -> its model settings; ``place_grid`` is short for
    ``extra={"place_grid": place_grid}``); pool outcomes per group. With ``data`` the maps
    are in that data setting, which replaces the data section of ``training``; without,
    they are in ``training.data``'s."""
    if place_grid is not None:
        extra = {**(extra or {}), "place_grid": place_grid}
    if data is not None:
        training = in_data_setting(maps, training, data)
    if settings.partitions is not None:
        k, attempts = settings.partitions, training.model.attempts
        model = replace(training.model, partitions=k, attempts=None if attempts is None else max(attempts, k))
        training = replace(training, model=model)
    categories = maps[0].categories
    groups, folds, history = {}, {}, {}
    for group in settings.groups:
        pooled = Outcomes()
        for split in make_splits(group, maps):
            methods = train_methods(split, training, progress, extra)
            outcomes = evaluate_fold(split, methods, settings, progress)
            folds[split.name] = outcomes.summary(categories)
            template = next(m for m in methods if isinstance(m, TemplateMethod))
            history[split.name] = {name: h[-1] for name, h in template.model.history.items()}
            pooled.extend(outcomes)
        groups[group] = pooled.summary(categories)
    return EvaluationReport(
        categories=categories,
        settings={
            "evaluation": asdict(settings),
            "model": training.model.to_dict(),
            "data": asdict(training.data if data is None else data),
        },
        groups=groups,
        folds=folds,
        training=history,
        data="" if data is None else data.name,
        ceilings={b: neighbour_set_oracle([m for m in maps if m.building == b]).to_dict() for b in sorted({m.building for m in maps})},
    )


def evaluate_data_settings(
    cold_root: str | Path,
    data: Sequence[DataSetting],
    training: TrainingSettings,
    settings: EvalSettings,
    progress: bool = True,
    extra: Mapping[str, Any] | None = None,
) -> list[EvaluationReport]:
    """One report per data setting, on the COLD maps under ``cold_root`` as it gives them
    (``extra``: the registered methods to evaluate too, see :func:`run_evaluation`)."""
    return [run_evaluation(d.load(cold_root), training, settings, progress, data=d, extra=extra) for d in data]
