"""The place classifier: scan features -> calibrated per-category likelihoods.

    classifier = PlaceClassifier.train(samples, ClassifierConfig())
    likelihoods = place_likelihoods(classifier, grid_values, resolution, origin, positions)
    likelihoods = classifier.likelihoods(resample_laser_scan(...))   # a real laser's scans

Why likelihoods, not posteriors: the SPN already holds a prior over the categories (and
their arrangement), so the evidence it receives must be P(observation | category). The
network's posterior is trained under the training data's class frequencies; dividing it by
those frequencies leaves the likelihood up to a constant per row, which the SPN ignores.
Rows are scaled to a maximum of 1 and floored (:attr:`ClassifierConfig.min_likelihood`): a place
whose scan looks like nothing in the training data must not rule a category out.

Calibration: one temperature scales the logits so that the posteriors' confidence matches
their accuracy on data the network did not see. It is fitted by cross-fitting: a network per
fold of training *floors* (the sequences of one floor share its places) scores the floors
it left out, the temperature minimises the negative log-likelihood of those scores, and the
kept network is trained on all floors.

Scale augmentation: the training scans are also used scaled by each of
:attr:`ClassifierConfig.scales`. Buildings differ in size more than in shape (Freiburg's
one-person offices are larger than Stockholm's two-person ones, its corridors wider), so
absolute sizes transfer badly. On COLD it raised macro accuracy across buildings by .02-.07
and Freiburg -> Stockholm accuracy by .03-.06, leaving the other direction's within .01
(:mod:`topo_spn.classifier.compare`). Wider ranges (0.6-2) gain another .025 between
COLD's two buildings but lose within a building and on synthetic floors (README, "Place
classifier"), so the default stays at 0.8-1.25.

Training is full-batch Adam from a seeded initialisation: same samples and config, same
model (on one thread; torch's multithreaded reductions may differ in the last bits).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch
from scipy.optimize import minimize_scalar
from torch import nn

from topo_spn.classifier.errors import ClassifierError
from topo_spn.classifier.features import FEATURE_NAMES, scan_features
from topo_spn.classifier.samples import PlaceSamples, SampleError
from topo_spn.classifier.scan import Scan, ScanConfig, cast_scans
from topo_spn.data.grid import OccupancyGrid

ModelKind = Literal["logistic", "mlp"]
MODEL_KINDS: tuple[ModelKind, ...] = ("logistic", "mlp")
_TEMPERATURE_BOUNDS = (0.05, 20.0)


@dataclass(frozen=True)
class ClassifierConfig:
    """How the classifier is built and trained.

    ``kind``: ``logistic`` (multinomial logistic regression) or ``mlp`` (``layers`` hidden
    ReLU layers of ``hidden`` units). ``scales``: the factors the training scans are scaled
    by (1 for the scans as they are). ``calibration_folds``: floor folds of the temperature
    fit (fewer when there are fewer floors; a single floor is split by places).
    ``min_likelihood``: the smallest likelihood a category keeps.
    """

    kind: ModelKind = "mlp"
    hidden: int = 32
    layers: int = 2
    epochs: int = 300
    learning_rate: float = 0.01
    weight_decay: float = 0.03
    scales: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.25)
    calibration_folds: int = 3
    min_likelihood: float = 1e-3
    seed: int = 0
    scan: ScanConfig = field(default_factory=ScanConfig)

    def __post_init__(self) -> None:
        if self.kind not in MODEL_KINDS:
            raise ClassifierError(f"unknown classifier kind {self.kind!r}; known: {list(MODEL_KINDS)}")
        for name, lowest in (("hidden", 1), ("layers", 1), ("epochs", 1), ("calibration_folds", 2)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
                raise ClassifierError(f"{name} must be an int >= {lowest}, got {value!r}")
        if not (0 < self.learning_rate < math.inf and 0 <= self.weight_decay < math.inf):
            raise ClassifierError("learning_rate must be positive and weight_decay non-negative")
        if not 0 < self.min_likelihood < 1:
            raise ClassifierError(f"min_likelihood must be in (0, 1), got {self.min_likelihood}")
        object.__setattr__(self, "scales", tuple(float(f) for f in self.scales))
        if not self.scales or not all(math.isfinite(f) and f > 0 for f in self.scales):
            raise ClassifierError(f"scales must be positive factors, got {self.scales}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the model file stores it)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> ClassifierConfig:
        if not isinstance(data, dict):
            raise ClassifierError(f"classifier config must be a mapping, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        if unknown := sorted(set(data) - known):
            raise ClassifierError(f"unknown classifier config keys {unknown}; known: {sorted(known)}")
        values = dict(data)
        try:
            if "scan" in values:
                values["scan"] = ScanConfig(**values["scan"])
            return cls(**values)
        except TypeError as exc:
            raise ClassifierError(f"malformed classifier config: {exc}") from None


@dataclass(frozen=True)
class FeatureScaling:
    """Features -> network input: ``(log1p(x) - mean) / scale``. The log because every
    feature is non-negative and sizes are skewed (how many times larger a space is says
    more than by how many metres), the standardisation so that weight decay treats all alike."""

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, features: np.ndarray) -> FeatureScaling:
        logged = np.log1p(features)
        return cls(logged.mean(axis=0), np.maximum(logged.std(axis=0), 1e-6))

    def apply(self, features: np.ndarray) -> torch.Tensor:
        return torch.as_tensor((np.log1p(features) - self.mean) / self.scale, dtype=torch.float32)


def build_network(config: ClassifierConfig, num_features: int, num_classes: int) -> nn.Sequential:
    """The untrained network of ``config`` (layer names are the model file's tensor names)."""
    if config.kind == "logistic":
        return nn.Sequential(nn.Linear(num_features, num_classes))
    layers: list[nn.Module] = []
    width = num_features
    for _ in range(config.layers):
        layers += [nn.Linear(width, config.hidden), nn.ReLU()]
        width = config.hidden
    return nn.Sequential(*layers, nn.Linear(width, num_classes))


@dataclass
class PlaceClassifier:
    """A trained classifier: feature scaling, network, temperature and the training prior
    ``prior`` [C] (the class frequencies its posteriors assume)."""

    categories: tuple[str, ...]
    config: ClassifierConfig
    scaling: FeatureScaling
    network: nn.Module
    temperature: float
    prior: np.ndarray
    category_set: str = ""

    def __post_init__(self) -> None:
        self.categories = tuple(self.categories)
        self.prior = np.asarray(self.prior, dtype=np.float64)
        if len(self.categories) < 2 or len(set(self.categories)) != len(self.categories):
            raise ClassifierError(f"categories must be at least two distinct names, got {self.categories}")
        if self.prior.shape != (len(self.categories),) or self.prior.min() < 0 or not self.prior.sum() > 0:
            raise ClassifierError(f"prior must be {len(self.categories)} non-negative frequencies, got {self.prior}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ClassifierError(f"temperature must be positive, got {self.temperature}")
        mean, scale = self.scaling.mean, self.scaling.scale
        if mean.shape != (len(FEATURE_NAMES),) or scale.shape != (len(FEATURE_NAMES),):
            raise ClassifierError(f"feature scaling must have {len(FEATURE_NAMES)} entries")
        if not (np.isfinite(mean).all() and np.isfinite(scale).all() and scale.min() > 0):
            raise ClassifierError("feature scaling must be finite with positive scales")
        self.network.eval()

    @classmethod
    def train(
        cls, samples: PlaceSamples, config: ClassifierConfig | None = None, category_set: str = ""
    ) -> PlaceClassifier:
        """Train on ``samples`` (cast with ``config.scan``) and calibrate by cross-fitting
        over their floors."""
        config = config or ClassifierConfig()
        check_scan(samples.scans, config.scan)
        counts = samples.class_counts()
        if (counts > 0).sum() < 2:
            raise SampleError(f"training needs samples of at least two classes, got counts {counts.tolist()}")
        scaling, network = _fit(samples, config)
        temperature = fit_temperature(held_out_logits(samples, config), samples.labels)
        return cls(samples.categories, config, scaling, network, temperature, counts / counts.sum(), category_set)

    def logits(self, scan: Scan) -> np.ndarray:
        """Calibrated logits [N, C] of N scans (cast, or resampled from a laser)."""
        check_scan(scan, self.config.scan)
        return _network_logits(self.network, self.scaling, scan_features(scan)) / self.temperature

    def posteriors(self, scan: Scan) -> np.ndarray:
        """P(category | scan) [N, C] under the training prior."""
        return softmax(self.logits(scan))

    def likelihoods(self, scan: Scan) -> np.ndarray:
        """P(scan | category) [N, C], each row scaled to max 1 and floored (see module doc)."""
        return likelihoods_from_posteriors(self.posteriors(scan), self.prior, self.config.min_likelihood)


def check_scan(scan: Scan, config: ScanConfig) -> None:
    """A :class:`ClassifierError` unless ``scan`` has the rays the classifier was made for."""
    if scan.num_rays != config.num_rays or scan.max_range != config.max_range:
        raise ClassifierError(
            f"scan has {scan.num_rays} rays to {scan.max_range} m; the classifier works on "
            f"{config.num_rays} rays to {config.max_range} m"
        )


def place_likelihoods(
    classifier: PlaceClassifier,
    grid_values: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    positions: np.ndarray,
) -> np.ndarray:
    """Category likelihoods [N, C] of places on an occupancy grid, in one batch.

    ``grid_values``: int8 [H, W] in the nav_msgs/OccupancyGrid convention (row 0 at the
    origin's y, -1 unknown, 0..100 occupancy percent); ``resolution`` m per cell; ``origin``
    (x, y) of cell (0, 0)'s corner; ``positions`` [N, 2] places in the grid's frame (m).
    Columns follow ``classifier.categories``; every entry is in [config.min_likelihood, 1], each row's
    maximum is 1. Bad input raises a ``ValueError`` subclass naming the problem.
    """
    grid = OccupancyGrid(np.asarray(grid_values), float(resolution), float(origin[0]), float(origin[1]))
    return classifier.likelihoods(cast_scans(grid, positions, classifier.config.scan))


def softmax(logits: np.ndarray) -> np.ndarray:
    shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
    return shifted / shifted.sum(axis=1, keepdims=True)


def likelihoods_from_posteriors(posteriors: np.ndarray, prior: np.ndarray, min_likelihood: float) -> np.ndarray:
    """posterior / prior per row, scaled to max 1, at least ``min_likelihood``; a class the
    training data lacked (prior 0) has no evidence for it and gets the minimum."""
    seen = prior > 0
    ratio = np.where(seen, posteriors / np.where(seen, prior, 1.0), 0.0)
    return np.maximum(ratio / ratio.max(axis=1, keepdims=True), min_likelihood)


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """The temperature T minimising the mean negative log-likelihood of softmax(logits / T)."""
    rows = np.arange(len(labels))

    def nll(log_t: float) -> float:
        z = logits / math.exp(log_t)
        z = z - z.max(axis=1, keepdims=True)
        return float(-(z[rows, labels] - np.log(np.exp(z).sum(axis=1))).mean())

    low, high = (math.log(b) for b in _TEMPERATURE_BOUNDS)
    return float(math.exp(minimize_scalar(nll, bounds=(low, high), method="bounded").x))


def held_out_logits(samples: PlaceSamples, config: ClassifierConfig) -> np.ndarray:
    """Uncalibrated logits [N, C] of every sample from a network trained without its fold."""
    logits = np.zeros((len(samples), len(samples.categories)))
    for fold in calibration_folds(samples, config):
        scaling, network = _fit(samples.subset(~fold), config)
        logits[fold] = _network_logits(network, scaling, scan_features(samples.scans.subset(fold)))
    return logits


def calibration_folds(samples: PlaceSamples, config: ClassifierConfig) -> list[np.ndarray]:
    """Boolean masks of the held-out folds: floors dealt round-robin into up to
    ``calibration_folds`` folds; with a single floor, its places shuffled (seeded) instead."""
    floors = np.unique(samples.groups)
    if len(floors) >= 2:
        count = min(config.calibration_folds, len(floors))
        return [np.isin(samples.groups, floors[k::count]) for k in range(count)]
    order = np.random.default_rng(config.seed).permutation(len(samples))
    folds = config.calibration_folds
    return [np.isin(np.arange(len(samples)), order[k::folds]) for k in range(folds)]


def _fit(samples: PlaceSamples, config: ClassifierConfig) -> tuple[FeatureScaling, nn.Module]:
    """Scaling and network trained on all of ``samples``, each scan at every scale of
    ``config.scales`` (cross-entropy, full-batch Adam)."""
    features = np.concatenate([scan_features(samples.scans.scaled(f)) for f in config.scales])
    scaling = FeatureScaling.fit(features)
    inputs = scaling.apply(features)
    targets = torch.as_tensor(np.tile(samples.labels, len(config.scales)))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        network = build_network(config, inputs.shape[1], len(samples.categories))
    optimiser = torch.optim.Adam(network.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    loss = nn.CrossEntropyLoss()
    network.train()
    for _ in range(config.epochs):
        optimiser.zero_grad()
        loss(network(inputs), targets).backward()
        optimiser.step()
    return scaling, network.eval()


def _network_logits(network: nn.Module, scaling: FeatureScaling, features: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return network(scaling.apply(features)).double().numpy()
