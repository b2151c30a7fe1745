"""How good a place classifier is on labelled samples: accuracy and calibration.

Accuracy (overall, macro, per class, confusion) is the project's
:class:`~topo_spn.evaluation.metrics.Accuracy` of the posteriors' argmax. Calibration is
what makes the likelihoods usable as SPN evidence: the negative log-likelihood of the true
class and the expected calibration error (top-label confidence against accuracy in equal
bins of confidence).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from topo_spn.classifier.model import PlaceClassifier
from topo_spn.classifier.samples import PlaceSamples, SampleError
from topo_spn.evaluation.metrics import Accuracy

PROBABILITY_FLOOR = 1e-12  # a posterior of 0 for the true class would make the NLL infinite


@dataclass(frozen=True)
class ClassifierScores:
    """Scores of posteriors [N, C] against labels [N]."""

    accuracy: Accuracy
    nll: float
    ece: float

    @classmethod
    def of(cls, posteriors: np.ndarray, labels: np.ndarray, categories: tuple[str, ...]) -> ClassifierScores:
        if posteriors.shape != (len(labels), len(categories)) or not len(labels):
            raise SampleError(
                f"posteriors {posteriors.shape} do not fit {len(labels)} labels of {len(categories)} classes"
            )
        truth = posteriors[np.arange(len(labels)), labels]
        return cls(
            accuracy=Accuracy.of(posteriors.argmax(axis=1), labels, categories),
            nll=float(-np.log(np.maximum(truth, PROBABILITY_FLOOR)).mean()),
            ece=expected_calibration_error(posteriors, labels),
        )

    def to_dict(self) -> dict[str, Any]:
        return {"accuracy": self.accuracy.to_dict(), "nll": self.nll, "ece": self.ece}


def expected_calibration_error(posteriors: np.ndarray, labels: np.ndarray, bins: int = 10) -> float:
    """Sum over equal-width confidence bins of (share of samples) x |accuracy - mean confidence|,
    confidence being the top posterior."""
    confidence = posteriors.max(axis=1)
    correct = posteriors.argmax(axis=1) == labels
    which = np.minimum((confidence * bins).astype(np.int64), bins - 1)
    gap = np.bincount(which, weights=correct - confidence, minlength=bins)
    return float(np.abs(gap).sum() / len(labels))


def score_classifier(classifier: PlaceClassifier, samples: PlaceSamples) -> ClassifierScores:
    """Scores of ``classifier`` on ``samples`` (same categories in the same order)."""
    if samples.categories != classifier.categories:
        raise SampleError(f"samples have categories {samples.categories}, the classifier {classifier.categories}")
    return ClassifierScores.of(classifier.posteriors(samples.scans), samples.labels, samples.categories)
