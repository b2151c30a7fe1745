"""What ``topo-spn eval`` prints and writes: the evaluation reports as text tables and as
JSON, one section per data setting."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from topo_spn.evaluation.errors import EvaluationError
from topo_spn.evaluation.runner import EvaluationReport


def score_cell(value: float | None) -> str:
    """A score in a text table: three decimals, ``-`` where there is none (None or NaN)."""
    return "  -  " if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.3f}"


def format_report(report: EvaluationReport) -> str:
    """One accuracy table per (group, query protocol) and one AUROC table per group; groups
    are titled "<data setting> | <group>" where the report has a data setting."""
    lines: list[str] = []
    for group_name, results in report.groups.items():
        group = f"{report.data} | {group_name}" if report.data else group_name
        accuracy_keys = [k for k in results if not k.startswith("novelty")]
        for key in accuracy_keys:
            lines.append(f"\n{group} | {key}: accuracy on scored places")
            lines.append(f"{'method':22s} {'overall':>7s} {'macro':>7s} " + " ".join(f"{c:>7s}" for c in report.categories))
            for method, acc in results[key].items():
                cells = [score_cell(acc["overall"]), score_cell(acc["macro"])] + [score_cell(acc["per_class"][c]) for c in report.categories]
                lines.append(f"{method:22s} " + " ".join(f"{c:>7s}" for c in cells))
            first = next(iter(results[key].values()))
            lines.append(f"{'(places scored)':22s} {sum(first['counts'].values()):>7d} {'':>7s} "
                         + " ".join(f"{first['counts'][c]:>7d}" for c in report.categories))
        novelty_keys = [k for k in results if k.startswith("novelty")]
        if novelty_keys:
            lines.append(f"\n{group} | novelty AUROC, real vs swapped maps")
            lines.append(f"{'method':22s} " + " ".join(f"{k.removeprefix('novelty '):>10s}" for k in novelty_keys))
            for method in results[novelty_keys[0]]:
                lines.append(f"{method:22s} " + " ".join(f"{score_cell(results[k][method]['auroc']):>10s}" for k in novelty_keys))
            lines.append(f"{'(maps)':22s} " + " ".join(f"{next(iter(results[k].values()))['maps']:>10d}" for k in novelty_keys))
    if report.ceilings:
        lines.append(f"\n{report.data or 'maps'} | neighbour-set oracle (in-sample ceiling of decisions from the neighbours' classes)")
        lines.append(f"{'building':22s} {'overall':>7s} {'macro':>7s} " + " ".join(f"{c:>7s}" for c in report.categories))
    for building, acc in report.ceilings.items():
        cells = [score_cell(acc["overall"]), score_cell(acc["macro"])] + [score_cell(acc["per_class"][c]) for c in report.categories]
        lines.append(f"{building:22s} " + " ".join(f"{c:>7s}" for c in cells))
    return "\n".join(lines).lstrip("\n")


def format_reports(reports: Sequence[EvaluationReport]) -> str:
    """The tables of every report, one data setting after the other."""
    return "\n\n".join(format_report(r) for r in reports)


def write_json(reports: Sequence[EvaluationReport], path: str | Path) -> None:
    """{data setting: report} as JSON; two reports of one data setting would overwrite each other."""
    if len(names := [r.data for r in reports]) != len(set(names)):
        raise EvaluationError(f"reports of one data setting twice: {names}")
    sections = {r.data: r.to_json() for r in reports}
    Path(path).write_text(json.dumps(sections, indent=2, allow_nan=True) + "\n")
