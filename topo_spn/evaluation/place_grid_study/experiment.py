"""The thesis' place-grid experiments (section 5), run as floor-wise cross-validation.

Each fold trains the grid SPN on every sequence of all floors but one and tests on the
held-out floor's sequences (Stockholm: 4 floors, so 4 folds), and measures:

* the training likelihood curve (thesis Fig. "likelihood");
* grid completion (thesis Fig. "map completion"): accuracy of MPE (and of the marginals'
  argmax) on occluded blocks and random cells, over all occluded cells and over the
  occluded cells that hold a place, against the :mod:`~topo_spn.models.place_grid.baselines`;
* map completion: hidden place categories (a fraction, or all of them) inferred from the
  rest, against the template method's baselines (:mod:`topo_spn.models.baselines`);
* novelty (thesis Fig. "novelty"): mean log S of the training and validation maps with two
  classes swapped, and the AUROC of "lower log S = swapped";
* rotation: the held-out maps turned by each angle, scored by the plain SPN and by the
  rotation-invariant SPN of k orientations (same weights): mean log S and the accuracy of
  hidden places' MPE classes (places the window no longer covers count as errors).
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from topo_spn.evaluation.data import load_cold_eval_maps
from topo_spn.evaluation.metrics import auroc, masked_accuracy
from topo_spn.evaluation.place_grid_study.tasks import (
    block_mask,
    hidden_evidence,
    hide_categories,
    occlude,
    random_cell_mask,
)
from topo_spn.evaluation.protocols import SWAPS
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.swap import swap_labels
from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.baselines import Majority, NeighbourVote, PairwiseMRF
from topo_spn.models.map_evidence import labels as map_labels
from topo_spn.models.place_grid.baselines import CellPrior, neighbour_vote
from topo_spn.models.place_grid.model import PlaceGridConfig, PlaceGridModel
from topo_spn.models.place_grid.projection import LATENT, PlaceGrid, project_map
from topo_spn.models.place_grid.rotation import rotate_map
from topo_spn.viz.place_grid_figures import CompletionExample, MapUpdateExample

SPLITS = ("training", "validation")


@dataclass(frozen=True)
class ExperimentConfig:
    """What each fold measures (defaults: the thesis' tasks at a size that runs in minutes).

    Attributes:
        block: side (cells) of an occluded square region (5 cells = 7.5 m).
        random_fraction: share of cells occluded at random.
        occlusions: occlusions of each kind per map.
        hidden_fraction: share of places whose category is hidden in map completion.
        swaps: class pairs swapped for novelty (thesis: DW-CR, 1PO-2PO, 1PO-CR).
        orientations: k of the rotation-invariant SPN.
        rotation_degrees: angles of the rotation test; 22.5 is between two orientations.
        rotation_maps: held-out maps per fold in the rotation test.
        seed: seed of every random occlusion.
    """

    block: int = 5
    random_fraction: float = 0.2
    occlusions: int = 5
    hidden_fraction: float = 0.3
    swaps: tuple[tuple[str, str], ...] = SWAPS
    orientations: int = 8
    rotation_degrees: tuple[float, ...] = (0.0, 22.5, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
    rotation_maps: int = 8
    seed: int = 0


@dataclass
class FoldResult:
    """Numbers of one fold; nested dicts so that they go to JSON as they are."""

    held_out: str
    classes: list[str]
    unknown: str
    num_training: int
    num_validation: int
    history: list[float]
    log_likelihood: dict[str, float]  # split -> mean log S
    grid_completion: dict[str, dict[str, dict[str, dict[str, float]]]]  # task -> split -> method -> cells -> acc
    map_completion: dict[str, dict[str, dict[str, float]]]  # task -> split -> method -> accuracy
    novelty: dict[str, dict[str, dict[str, float]]]  # swap -> split -> {log_likelihood, auroc}
    rotation: dict[str, dict[str, dict[str, float]]]  # angle -> model -> {log_likelihood, accuracy}
    examples: dict[str, list[CompletionExample]] = field(default_factory=dict, repr=False)
    updates: list[MapUpdateExample] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The numbers (figure material left out)."""
        figures = ("examples", "updates")
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in figures}


# ---------------------------------------------------------------------- data
def load_floors(
    cold_root: str | Path, building: str = "Stockholm", categories: str = "thesis4", drop_unknown: bool = True
) -> dict[str, list[TopoMap]]:
    """The building's maps as evaluation maps (:func:`topo_spn.evaluation.data.load_cold_eval_maps`:
    class labels, placeholders made ordinary places so that their labels are ground truth and
    evidence), grouped by floor as the evaluation's ``floors`` split does."""
    floors: dict[str, list[TopoMap]] = defaultdict(list)
    for m in load_cold_eval_maps(cold_root, load_category_set(categories), drop_unknown):
        if m.building == building:
            floors[m.floor].append(m.topo_map)
    return dict(sorted(floors.items()))


# ---------------------------------------------------------------------- the folds
def cross_validate(
    floors: Mapping[str, Sequence[TopoMap]],
    config: PlaceGridConfig,
    experiment: ExperimentConfig = ExperimentConfig(),
    held_out_floors: Sequence[str] | None = None,
    progress: bool = False,
) -> list[FoldResult]:
    """One fold per held-out floor (default: every floor): train on the others, test on it."""
    held_out_floors = list(floors) if held_out_floors is None else list(held_out_floors)
    if unknown := [f for f in held_out_floors if f not in floors]:
        raise ValueError(f"cannot hold out {unknown}: the floors are {list(floors)}")
    if len(floors) < 2:
        raise ValueError(f"cross-validation needs at least two floors, got {list(floors)}")
    results = []
    for held_out in tqdm(held_out_floors, desc="place-grid folds", unit="fold", disable=not progress):
        training = [m for floor, maps in floors.items() if floor != held_out for m in maps]
        results.append(run_fold(held_out, training, list(floors[held_out]), config, experiment))
    return results


def run_fold(
    held_out: str,
    training: Sequence[TopoMap],
    validation: Sequence[TopoMap],
    config: PlaceGridConfig,
    experiment: ExperimentConfig,
) -> FoldResult:
    """Train on ``training`` and run every measurement on both splits."""
    model = PlaceGridModel.train(training, dataclasses.replace(config, orientations=1))
    splits = {"training": list(training), "validation": list(validation)}
    rng = np.random.default_rng(experiment.seed)
    examples: dict[str, list[CompletionExample]] = {}
    grid_scores: dict[str, dict[str, Any]] = defaultdict(dict)
    prior = CellPrior(np.stack([_truth(model, m).values for m in training]), model.states.num_states)
    for split, maps in splits.items():
        scores, examples[split] = _grid_completion(model, prior, maps, experiment, rng)
        for task, by_method in scores.items():
            grid_scores[task][split] = by_method
    baselines = [cls.fit(training, model.categories) for cls in (Majority, NeighbourVote, PairwiseMRF)]
    map_scores: dict[str, dict[str, Any]] = defaultdict(dict)
    for split, maps in splits.items():
        for task, scores in _map_completion(model, baselines, maps, experiment, rng).items():
            map_scores[task][split] = scores
    return FoldResult(
        held_out=held_out,
        classes=list(model.states.classes),
        unknown=model.states.unknown,
        num_training=len(training),
        num_validation=len(validation),
        history=list(model.history),
        log_likelihood={split: float(model.log_likelihood(maps).mean()) for split, maps in splits.items()},
        grid_completion=dict(grid_scores),
        map_completion=dict(map_scores),
        novelty=_novelty(model, splits, experiment),
        rotation=_rotation(model, validation[: experiment.rotation_maps], experiment, rng),
        examples=examples,
        updates=_updates(model, validation[0], experiment, rng) if validation else [],
    )


def _truth(model: PlaceGridModel, topo_map: TopoMap) -> PlaceGrid:
    return project_map(topo_map, model.config.grid, model.states)


def _grid_completion(
    model: PlaceGridModel,
    prior: CellPrior,
    maps: Sequence[TopoMap],
    experiment: ExperimentConfig,
    rng: np.random.Generator,
) -> tuple[dict[str, dict[str, dict[str, float]]], list[CompletionExample]]:
    """task -> method -> {"all cells", "place cells"} accuracy on the occluded cells, and the
    figure's examples: three blocks (spread over the maps), one random occlusion."""
    spec, states = model.config.grid, model.states
    makers: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "block": lambda values: block_mask(values, spec, experiment.block, states.empty, rng),
        "random": lambda values: random_cell_mask(spec.num_cells, experiment.random_fraction, rng),
    }
    scores: dict[str, dict[str, dict[str, float]]] = {}
    examples: list[CompletionExample] = []
    for task, make in makers.items():
        truths, masks = [], []
        for topo_map in maps:
            grid = _truth(model, topo_map)
            for _ in range(experiment.occlusions):
                truths.append(grid)
                masks.append(make(grid.values))
        lam = np.stack([occlude(g.evidence, mask) for g, mask in zip(truths, masks)])
        done = model.complete_grids(lam)
        queries = [np.where(mask, LATENT, g.values) for g, mask in zip(truths, masks)]
        predictions = {
            "SPN MPE": done.assignment,
            "SPN marginals": done.marginals.argmax(axis=2),
            "cell prior": np.stack([prior.complete(q) for q in queries]),
            "neighbour vote": np.stack([neighbour_vote(q, spec, states.num_states, states.empty) for q in queries]),
        }
        truth = np.stack([g.values for g in truths])
        mask = np.stack(masks) & (truth != LATENT)
        places = mask & (truth != states.empty)
        scores[task] = {
            name: {"all cells": masked_accuracy(p, truth, mask), "place cells": masked_accuracy(p, truth, places)}
            for name, p in predictions.items()
        }
        shape = (spec.rows, spec.cols)
        examples.extend(
            CompletionExample(truths[i].image(), queries[i].reshape(shape), done.assignment[i].reshape(shape), task)
            for i in np.linspace(0, len(truths) - 1, 3 if task == "block" else 1).astype(int)
        )
    return scores, examples


def _map_completion(
    model: PlaceGridModel,
    baselines: Sequence[Any],
    maps: Sequence[TopoMap],
    experiment: ExperimentConfig,
    rng: np.random.Generator,
) -> dict[str, dict[str, float]]:
    """task -> method -> accuracy of the marginals' argmax on the hidden places."""
    hits: dict[str, dict[str, list[np.ndarray]]] = {"hidden places": defaultdict(list), "all places": defaultdict(list)}
    c = len(model.categories)
    for topo_map in maps:
        truth = map_labels(topo_map, model.categories)
        masks = {
            "hidden places": rng.random(truth.size) < experiment.hidden_fraction,
            "all places": np.ones(truth.size, dtype=bool),
        }
        lam = np.stack([hidden_evidence(truth, mask, c) for mask in masks.values()])
        answers = {"place grid": model.marginals(topo_map, lam)}
        answers |= {b.name: b.marginals(topo_map, lam) for b in baselines}
        for b, (task, mask) in enumerate(masks.items()):
            scored = mask & (truth >= 0)
            for name, marginals in answers.items():
                hits[task][name].append(marginals[b].argmax(axis=1)[scored] == truth[scored])
    return {task: {name: float(np.concatenate(h).mean()) for name, h in by.items()} for task, by in hits.items()}


def _novelty(
    model: PlaceGridModel, splits: Mapping[str, Sequence[TopoMap]], experiment: ExperimentConfig
) -> dict[str, dict[str, dict[str, float]]]:
    """swap -> split -> mean log S of the swapped maps and AUROC against the unswapped ones."""
    normal = {split: model.log_likelihood(maps) for split, maps in splits.items()}
    result: dict[str, dict[str, dict[str, float]]] = {
        "none": {split: {"log_likelihood": float(v.mean()), "auroc": math.nan} for split, v in normal.items()}
    }
    for a, b in experiment.swaps:
        result[f"{a}-{b}"] = {}
        for split, maps in splits.items():
            swapped = model.log_likelihood([swap_labels(m, a, b) for m in maps])
            # Novel = positive; a lower log S should flag it, so the score is -log S.
            auc = auroc(-normal[split], -swapped)
            result[f"{a}-{b}"][split] = {"log_likelihood": float(swapped.mean()), "auroc": auc}
    return result


def _rotation(
    model: PlaceGridModel, maps: Sequence[TopoMap], experiment: ExperimentConfig, rng: np.random.Generator
) -> dict[str, dict[str, dict[str, float]]]:
    """angle -> {"plain", "rotation-invariant"} -> mean log S and hidden-place accuracy."""
    models = {"plain": model, "rotation-invariant": model.with_rotation(experiment.orientations)}
    truths = [np.array([p.category for p in m.places.values()], dtype=object) for m in maps]
    hidden = [(rng.random(t.size) < experiment.hidden_fraction) & (t != None) for t in truths]  # noqa: E711
    queries = [hide_categories(m, h) for m, h in zip(maps, hidden)]
    result: dict[str, dict[str, dict[str, float]]] = {}
    for degrees in experiment.rotation_degrees:
        angle = math.radians(degrees)
        turned = [rotate_map(m, angle) for m in maps]
        result[f"{degrees:g}"] = {}
        for name, m in models.items():
            hits = [
                np.array(m.infer(rotate_map(q, angle)).most_likely, dtype=object)[h] == t[h]
                for q, h, t in zip(queries, hidden, truths)
            ]
            result[f"{degrees:g}"][name] = {
                "log_likelihood": float(m.log_likelihood(turned).mean()),
                "accuracy": float(np.concatenate(hits).mean()) if hits else math.nan,
            }
    return result


def _updates(
    model: PlaceGridModel, topo_map: TopoMap, experiment: ExperimentConfig, rng: np.random.Generator
) -> list[MapUpdateExample]:
    """The map with a fraction of its categories hidden, and with all of them hidden."""
    shape = (model.config.grid.rows, model.config.grid.cols)
    updates = []
    for title, hidden in (
        ("random places hidden", rng.random(len(topo_map)) < experiment.hidden_fraction),
        ("all places hidden", np.ones(len(topo_map), dtype=bool)),
    ):
        query = hide_categories(topo_map, hidden)
        result = model.infer(query)
        updates.append(
            MapUpdateExample(title, query, result.grid.image(), result.completed(query), result.cell_mpe.reshape(shape))
        )
    return updates


# ---------------------------------------------------------------------- summaries
def summarise(results: Sequence[FoldResult]) -> dict[str, Any]:
    """Mean and standard deviation over folds of every number (same nesting as a fold)."""

    def combine(values: Sequence[Any]) -> Any:
        if isinstance(values[0], Mapping):
            return {key: combine([v[key] for v in values]) for key in values[0]}
        array = np.asarray(values, dtype=np.float64)
        return {"mean": float(np.nanmean(array)), "std": float(np.nanstd(array))} if np.isfinite(array).any() else None

    folds = [r.to_dict() for r in results]
    keys = ("log_likelihood", "grid_completion", "map_completion", "novelty", "rotation")
    return {key: combine([f[key] for f in folds]) for key in keys} | {
        "final_training_log_likelihood": combine([r.history[-1] for r in results])
    }
