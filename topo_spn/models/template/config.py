"""Settings of the template method: what the model is (templates, SPN shape, K) and how it
is trained, plus the data settings of ``topo-spn train`` / ``eval`` (``config/training/*.yaml``).

The YAML file has two sections::

    data:  {categories: thesis4, drop_unknown: true}
    model: {templates: [...], train_partitions: 10, partitions: 40, attempts: 80, seed: 0,
            spn: {num_decompositions: 3, ...}, fit: {method: soft_em, epochs: 30, ...}}

Unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from topo_spn.config_files import find_config
from topo_spn.graph.templates import TemplateError, template_list
from topo_spn.models.errors import ModelError
from topo_spn.models.template.instance_spn import MIXINGS
from topo_spn.models.template.map_beliefs import BPSettings
from topo_spn.spn.learning import FitConfig
from topo_spn.spn.structure import SPNShape

Beliefs = Literal["map", "partitions"]
BELIEFS: tuple[Beliefs, ...] = ("map", "partitions")


class TemplateConfigError(ModelError, ValueError):
    """A training settings file or dict is malformed."""


TEMPLATE_SHAPE = SPNShape(num_sums=None, num_input_mixtures=None)
"""The template SPNs' default shape: sums and input mixtures follow the category set,
``max(5, C)`` for C categories (:meth:`SPNShape.for_categories`). On COLD, 5 x 5 is enough for
the five classes of ``thesis4`` with UN kept (8 x 8 and 12 x 12 changed cross-building
accuracy by less than .01 at 1.5-3x the time), while the ten classes of ``cold10`` at 5 x 5
never corrected a corrupted kitchen, lab, meeting room or bathroom (docs/design.md,
"Template SPNs")."""


@dataclass(frozen=True)
class TemplateConfig:
    """The template model's settings.

    Attributes:
        templates: partitioning order, largest first, ending with ``singleton``.
        train_partitions: partitions of each training map (the thesis uses 10).
        partitions: K, partitions of the instance SPN at inference (GraphSPN used 5-40).
        attempts: partition attempts at inference, of which the K with the fewest
            occurrences are kept; ``None`` means K (no selection).
        beliefs: what :meth:`TemplateModel.infer` returns as marginals by default:
            ``"map"`` (map-wide loopy BP with the template SPNs as factors, settings ``bp``;
            see :mod:`topo_spn.models.template.map_beliefs`) or ``"partitions"`` (the instance SPN's
            partitions, mixed as ``mixing`` says).
        bp: loopy BP settings of the map-wide beliefs.
        mixing: how the partitions' marginals are mixed with ``beliefs="partitions"``:
            ``"prior"`` (the default: the average of the K partitions' own exact marginals,
            an ensemble) or ``"posterior"`` (the instance SPN's exact marginals, which weigh
            each partition by how well it explains the evidence). The posterior weighting
            favours partitions that leave the unknown places in small templates, so it
            completes maps worse; see ``InstanceSPN.query`` and the README's evaluation.
        spn: shape of the template SPNs (the seed of each is ``seed`` plus its index).
        fit: how each template SPN is trained (``progress`` is set at run time).
        seed: seed of training partitions and SPN structures.
        calibration_folds: the novelty calibration's per-place log-likelihoods come from
            models trained with each of this many folds of the training maps held out
            (cross-fitting), so that a new map like the training maps scores ~0.5, not ~1;
            0 or 1 calibrates on the training maps themselves (in-sample, biased).
    """

    templates: tuple[str, ...] = ("isolated", "pair_of_threes", "three", "pair", "singleton")
    train_partitions: int = 10
    partitions: int = 40
    attempts: int | None = None
    beliefs: str = "map"
    bp: BPSettings = field(default_factory=BPSettings)
    mixing: str = "prior"
    spn: SPNShape = TEMPLATE_SHAPE
    fit: FitConfig = field(default_factory=lambda: FitConfig(method="soft_em", epochs=100, progress=False))
    seed: int = 0
    calibration_folds: int = 3

    def __post_init__(self) -> None:
        object.__setattr__(self, "templates", tuple(self.templates))
        if not isinstance(self.calibration_folds, int) or self.calibration_folds < 0:
            raise TemplateConfigError(f"calibration_folds must be an integer >= 0, got {self.calibration_folds!r}")
        try:
            template_list(self.templates)
        except TemplateError as exc:
            raise TemplateConfigError(str(exc)) from None
        for name in ("train_partitions", "partitions"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise TemplateConfigError(f"{name} must be a positive integer, got {value!r}")
        if self.beliefs not in BELIEFS:
            raise TemplateConfigError(f"beliefs must be one of {list(BELIEFS)}, got {self.beliefs!r}")
        if self.mixing not in MIXINGS:
            raise TemplateConfigError(f"mixing must be one of {list(MIXINGS)}, got {self.mixing!r}")
        if self.attempts is not None and (not isinstance(self.attempts, int) or self.attempts < self.partitions):
            raise TemplateConfigError(f"attempts must be null or >= partitions ({self.partitions}), got {self.attempts!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON/YAML-ready form (the model file stores it)."""
        data = dataclasses.asdict(self)
        data["templates"] = list(self.templates)
        data["fit"].pop("progress")
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> TemplateConfig:
        data = as_mapping(data, f"{source}: model")
        check_keys(data, {f.name for f in dataclasses.fields(cls)}, f"{source}: model")
        try:
            if "spn" in data:
                spn = as_mapping(data["spn"], f"{source}: model.spn")
                check_keys(spn, {f.name for f in dataclasses.fields(SPNShape)}, f"{source}: model.spn")
                data["spn"] = dataclasses.replace(TEMPLATE_SHAPE, **spn)
            if "bp" in data:
                bp = as_mapping(data["bp"], f"{source}: model.bp")
                check_keys(bp, {f.name for f in dataclasses.fields(BPSettings)}, f"{source}: model.bp")
                data["bp"] = BPSettings(**bp)
            if "fit" in data:
                fit = as_mapping(data["fit"], f"{source}: model.fit")
                check_keys(fit, {f.name for f in dataclasses.fields(FitConfig)} - {"progress"}, f"{source}: model.fit")
                data["fit"] = FitConfig(**fit, progress=False)
            if "templates" in data:
                data["templates"] = tuple(data["templates"])
            return cls(**data)
        except (TypeError, ValueError) as exc:  # TemplateConfigError included: add the source
            raise TemplateConfigError(f"{source}: {exc}") from None


@dataclass(frozen=True)
class DataSettings:
    """How raw-labelled maps become training maps: the category set and whether places of
    its unknown class are dropped (the thesis does)."""

    categories: str = "thesis4"
    drop_unknown: bool = True

    def __post_init__(self) -> None:
        # Checked here, not by each file parser, so that every settings file (template,
        # place grid) rejects e.g. ``drop_unknown: "no"`` instead of reading it as true.
        if not isinstance(self.categories, str) or not isinstance(self.drop_unknown, bool):
            raise TemplateConfigError("data.categories must be a string and data.drop_unknown a boolean")

    @classmethod
    def from_dict(cls, data: Any, source: str, error: type[ValueError] = TemplateConfigError) -> DataSettings:
        """The ``data`` section of the settings file ``source``; malformed content raises ``error``."""
        data = as_mapping(data, f"{source}: data", error)
        check_keys(data, {f.name for f in dataclasses.fields(cls)}, f"{source}: data", error)
        try:
            return cls(**data)
        except TemplateConfigError as exc:
            raise error(f"{source}: {exc}") from None


@dataclass(frozen=True)
class TrainingSettings:
    """The content of a ``config/training/*.yaml`` file."""

    data: DataSettings = field(default_factory=DataSettings)
    model: TemplateConfig = field(default_factory=TemplateConfig)

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> TrainingSettings:
        data_settings, model = settings_sections(data, source)
        return cls(data_settings, TemplateConfig.from_dict(model, source))

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrainingSettings:
        return cls.from_dict(read_settings_file(path, "training settings"), str(path))


def read_settings_file(path: str | Path, what: str, error: type[ValueError] = TemplateConfigError) -> Any:
    """The parsed YAML of a settings file; an unreadable file raises ``error``, so that a
    command reports it like any other bad setting."""
    try:
        return yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise error(f"{path}: cannot read {what}: {exc}") from exc


def settings_sections(
    raw: Any, source: str, error: type[ValueError] = TemplateConfigError
) -> tuple[DataSettings, dict[str, Any]]:
    """The parsed ``data`` section and the raw ``model`` section of a ``config/training``
    file (every method's file has this layout; an empty file means all defaults)."""
    raw = as_mapping(raw if raw is not None else {}, source, error)
    check_keys(raw, {"data", "model"}, source, error)
    return DataSettings.from_dict(raw.get("data", {}), source, error), raw.get("model", {})


def as_mapping(value: Any, where: str, error: type[ValueError] = TemplateConfigError) -> dict[str, Any]:
    """A copy of the settings section ``value`` (``where`` names it in the ``error``)."""
    if not isinstance(value, Mapping):
        raise error(f"{where} must be a mapping, got {type(value).__name__}")
    return dict(value)


def check_keys(
    data: Mapping[str, Any], allowed: set[str], where: str, error: type[ValueError] = TemplateConfigError
) -> None:
    """Unknown keys are errors: a typo must not silently fall back to a default."""
    if unknown := sorted(set(data) - allowed):
        raise error(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def default_settings_path() -> Path:
    """``config/training/template.yaml`` of the checkout or the installed package
    (raises :class:`topo_spn.config_files.ConfigNotFoundError` when neither has it)."""
    return find_config("training/template.yaml")
