"""Metrics: accuracy (overall, macro over classes, per class; or on a mask) and AUROC."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata


@dataclass(frozen=True)
class Accuracy:
    """Accuracy of predictions against truth. ``macro`` averages the per-class accuracies
    of the classes present in the truth (a rare class weighs as much as a common one).
    ``confusion[t][p]`` counts places of true class t predicted as p: it shows *which*
    classes a method trades for which (e.g. every hidden office called 1PO)."""

    overall: float
    macro: float
    per_class: dict[str, float]
    counts: dict[str, int]
    confusion: list[list[int]]

    @classmethod
    def of(cls, predicted: np.ndarray, truth: np.ndarray, categories: tuple[str, ...]) -> Accuracy:
        predicted, truth = np.asarray(predicted).ravel(), np.asarray(truth).ravel()
        keep = truth >= 0
        predicted, truth = predicted[keep], truth[keep]
        per_class, counts = {}, {}
        for c, name in enumerate(categories):
            mask = truth == c
            counts[name] = int(mask.sum())
            per_class[name] = float(np.mean(predicted[mask] == c)) if mask.any() else float("nan")
        present = [v for v in per_class.values() if not np.isnan(v)]
        overall = float(np.mean(predicted == truth)) if truth.size else float("nan")
        c = len(categories)
        confusion = np.bincount(truth * c + predicted, minlength=c * c).reshape(c, c).tolist()
        return cls(overall, float(np.mean(present)) if present else float("nan"), per_class, counts, confusion)

    def to_dict(self) -> dict:
        return {
            "overall": self.overall,
            "macro": self.macro,
            "per_class": self.per_class,
            "counts": self.counts,
            "confusion": self.confusion,
        }


def masked_accuracy(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> float:
    """Fraction of ``mask`` entries where ``predicted`` equals ``truth`` (NaN if none): for
    values that are not categories, e.g. the place-grid study's cell states."""
    mask = np.asarray(mask, dtype=bool)
    return float(np.mean(predicted[mask] == truth[mask])) if mask.any() else float("nan")


def auroc(negative: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve of scores (higher = more positive), ties counting one half:
    the probability that a random positive scores above a random negative (Mann-Whitney U)."""
    negative, positive = np.asarray(negative, float).ravel(), np.asarray(positive, float).ravel()
    if negative.size == 0 or positive.size == 0:
        return float("nan")
    ranks = rankdata(np.concatenate([negative, positive]))
    u = ranks[negative.size :].sum() - positive.size * (positive.size + 1) / 2
    return float(u / (negative.size * positive.size))
