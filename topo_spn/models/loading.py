"""Load a model file of any registered method and answer in one shape, for the inference node.

The template and the place-grid methods return richer, method-specific results
(:class:`~topo_spn.models.template.model.TemplateInference`,
:class:`~topo_spn.models.place_grid.model.PlaceGridInference`); a consumer that only wants
"beliefs per place" — the ROS node, the demo — gets :class:`Beliefs` from an
:class:`InferenceModel` and does not care which method produced them. Which methods exist,
and how each one's files are read, is the registry's (:mod:`topo_spn.models.registry`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.errors import ModelError
from topo_spn.models.registry import get_method, method_names
from topo_spn.models.superseded import StopCheck

METHODS: tuple[str, ...] = method_names()
"""The built-in methods (the node's ``method`` choices); :func:`load_model` also accepts
methods registered later."""


class ModelLoadError(ModelError, ValueError):
    """A model file is missing, of another method, or unreadable; the message says which."""


@dataclass(frozen=True)
class Beliefs:
    """Per place (``topo_map.arrays()`` order): marginals [N, C] over ``categories``, the
    category in the MPE completion (None where the method cannot say), per-place novelty
    (NaN where not defined); per map: log-likelihood and the calibrated novelty in [0, 1]."""

    place_ids: np.ndarray
    categories: tuple[str, ...]
    marginals: np.ndarray
    mpe: list[str | None]
    place_novelty: np.ndarray
    log_likelihood: float
    novelty: float


class InferenceModel(Protocol):
    """What the node and the demo need of a loaded model, whatever its method.

    A model may also offer ``upkeep() -> bool``: work that can wait until the last map has
    been answered, which the node does after publishing (True if there was any). It must
    never change what later maps are answered. A model without it defers nothing."""

    @property
    def method(self) -> str:
        """The registry name of the model's method (it labels the published maps)."""

    @property
    def categories(self) -> tuple[str, ...]:
        """The categories of :attr:`Beliefs.marginals`, in order."""

    def infer(
        self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = 0, should_stop: StopCheck | None = None
    ) -> Beliefs:
        """Beliefs of every place; methods without partitions or randomness ignore ``partitions``/``seed``.
        ``should_stop`` (optional) may end the work with :class:`~topo_spn.models.superseded.Superseded`
        (a method whose inference is one short pass may never ask it).
        A map of another category set than :attr:`categories` raises
        :class:`~topo_spn.models.map_evidence.CategoryMismatchError` (the node refuses it with that message)."""


LoadedModel = InferenceModel  # the name the inference node imports


@dataclass(frozen=True)
class TrainedModelAdapter:
    """What every method's :class:`InferenceModel` shares: the trained model it answers
    with, read from a file by its class's ``load``, and that model's categories. A method
    sets ``method`` and ``model_class`` and writes ``infer``."""

    model: Any
    method: ClassVar[str]
    model_class: ClassVar[Any]

    @classmethod
    def load(cls, path: Path) -> TrainedModelAdapter:
        return cls(cls.model_class.load(path))

    @property
    def categories(self) -> tuple[str, ...]:
        return tuple(self.model.categories)


def load_model(path: Path, method: str) -> InferenceModel:
    """The model at ``path``, which must be a ``method`` model file."""
    if method not in method_names():
        raise ModelLoadError(f"unknown method {method!r}; use one of {', '.join(method_names())}")
    path = Path(path)
    if not path.exists():
        raise ModelLoadError(f"{path}: no such model file")
    if not path.is_file():
        kind = "a directory" if path.is_dir() else "not a regular file (a device, pipe or socket)"
        raise ModelLoadError(f"{path}: is {kind}, not a model file")
    try:
        return get_method(method).load(path)
    except (ValueError, OSError) as exc:  # the file formats' errors are ValueErrors
        raise ModelLoadError(f"{path}: not a usable {method} model: {exc}") from exc
