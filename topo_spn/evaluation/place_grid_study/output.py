"""Writing the place-grid experiment out: the thesis figures (PNG), every number as JSON,
and a Markdown summary with per-fold and mean +- std tables."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from topo_spn.evaluation.place_grid_study.experiment import SPLITS, ExperimentConfig, FoldResult, summarise
from topo_spn.models.place_grid.projection import CellStates
from topo_spn.viz.place_grid_figures import (
    plot_completion,
    plot_likelihood_curves,
    plot_map_update,
    plot_novelty,
    plot_rotation,
)


def write_report(results: Sequence[FoldResult], experiment: ExperimentConfig, out: Path) -> list[Path]:
    """Figures under ``out/figures``, ``out/results.json`` and ``out/summary.md``; returns the paths."""
    out = Path(out)
    summary = summarise(results)
    figures = out / "figures"
    first = results[0]
    states = CellStates(tuple(first.classes), first.unknown)
    paths = [
        plot_likelihood_curves([r.history for r in results], figures / "likelihood.png"),
        plot_completion(first.examples["training"], first.examples["validation"], states, figures / "completion.png"),
        plot_novelty(
            summary["final_training_log_likelihood"]["mean"],
            {swap: _mean_std(by["training"]["log_likelihood"]) for swap, by in summary["novelty"].items()},
            {swap: _mean_std(by["validation"]["log_likelihood"]) for swap, by in summary["novelty"].items()},
            figures / "novelty.png",
        ),
        plot_map_update(first.updates, states, figures / "map_update.png"),
        plot_rotation(summary["rotation"], experiment.orientations, figures / "rotation.png"),
    ]
    numbers = {"folds": [r.to_dict() for r in results], "summary": summary}
    (out / "results.json").write_text(json.dumps(_json_ready(numbers), indent=1, allow_nan=False))
    (out / "summary.md").write_text(markdown_summary(results, summary, experiment))
    return [*paths, out / "results.json", out / "summary.md"]


def _json_ready(value: Any) -> Any:
    """``value`` with NaN (undefined numbers) as null: strict JSON."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    return None if isinstance(value, float) and math.isnan(value) else value


def _mean_std(stats: dict[str, float]) -> tuple[float, float]:
    return stats["mean"], stats["std"]


def _mean_std_cell(stats: dict[str, float] | None, digits: int = 3) -> str:
    return "-" if stats is None else f"{stats['mean']:.{digits}f} ± {stats['std']:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(str(c) for c in row) + " |" for row in rows),
        "",
    ]


def markdown_summary(results: Sequence[FoldResult], summary: dict[str, Any], experiment: ExperimentConfig) -> str:
    """The numbers as Markdown: per fold, then mean ± std over the folds."""
    folds = [r.held_out for r in results]
    lines = ["# Place-grid method: floor cross-validation", ""]
    lines += ["## Likelihood (mean log S per map, nats)", ""]
    lines += _table(
        ["held-out floor", "training maps", "validation maps", "final training", "training", "validation"],
        [
            [r.held_out, r.num_training, r.num_validation, f"{r.history[-1]:.1f}"]
            + [f"{r.log_likelihood[s]:.1f}" for s in SPLITS]
            for r in results
        ],
    )
    lines += [f"## Grid completion (accuracy on occluded cells; block {experiment.block}x{experiment.block}, "
              f"random {experiment.random_fraction:.0%} of cells)", ""]
    for task, by_split in summary["grid_completion"].items():
        for split, by_method in by_split.items():
            rows = []
            for method, cells in by_method.items():
                per_fold = [f"{r.grid_completion[task][split][method]['place cells']:.3f}" for r in results]
                rows.append([method, _mean_std_cell(cells["all cells"]), _mean_std_cell(cells["place cells"]), *per_fold])
            lines += [f"### {task}, {split} maps", ""]
            lines += _table(["method", "all cells", "place cells", *(f"place cells, {f}" for f in folds)], rows)
    lines += [f"## Map completion (accuracy on hidden places; {experiment.hidden_fraction:.0%} hidden or all)", ""]
    for task, by_split in summary["map_completion"].items():
        rows = []
        for method in by_split["validation"]:
            per_fold = [f"{r.map_completion[task]['validation'][method]:.3f}" for r in results]
            rows.append([method, _mean_std_cell(by_split["training"][method]), _mean_std_cell(by_split["validation"][method]), *per_fold])
        lines += [f"### {task}", ""]
        lines += _table(["method", "training", "validation", *(f"validation, {f}" for f in folds)], rows)
    lines += ["## Novelty (mean log S per map of swapped maps; AUROC of lower log S = swapped)", ""]
    rows = []
    for swap, by_split in summary["novelty"].items():
        rows.append(
            [swap]
            + [_mean_std_cell(by_split[s]["log_likelihood"], 1) for s in SPLITS]
            + [_mean_std_cell(by_split[s]["auroc"]) for s in SPLITS]
        )
    lines += _table(["swap", "log S training", "log S validation", "AUROC training", "AUROC validation"], rows)
    lines += [f"## Rotation ({experiment.rotation_maps} held-out maps per fold, k = {experiment.orientations})", ""]
    rows = []
    for angle, by_model in summary["rotation"].items():
        rows.append(
            [f"{angle}°"]
            + [_mean_std_cell(by_model[m]["log_likelihood"], 1) for m in ("plain", "rotation-invariant")]
            + [_mean_std_cell(by_model[m]["accuracy"]) for m in ("plain", "rotation-invariant")]
        )
    lines += _table(["rotation", "log S plain", "log S invariant", "accuracy plain", "accuracy invariant"], rows)
    return "\n".join(lines)
