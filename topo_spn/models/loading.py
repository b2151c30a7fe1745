"""Load a model file of either method and answer in one shape, for the inference node.

The template and the place-grid methods return richer, method-specific results
(:class:`~topo_spn.models.template_model.TemplateInference`,
:class:`~topo_spn.models.place_grid_model.PlaceGridInference`); a consumer that only wants
"beliefs per place" — the ROS node, the demo — gets :class:`Beliefs` from
:class:`LoadedModel` and does not care which method produced them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.errors import ModelError

METHODS: tuple[str, ...] = ("template", "place_grid")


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


class LoadedModel:
    """A model of either method behind one ``infer``."""

    def __init__(self, model, method: str) -> None:
        self.model, self.method = model, method

    @property
    def categories(self) -> tuple[str, ...]:
        return tuple(self.model.categories)

    def infer(self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = 0) -> Beliefs:
        """Beliefs of every place; ``partitions``/``seed`` apply to the template method."""
        if self.method == "template":
            r = self.model.infer(topo_map, partitions=partitions, seed=seed)
            return Beliefs(r.place_ids, r.categories, r.marginals, r.most_likely(), r.place_novelty, r.log_likelihood, r.novelty)
        r = self.model.infer(topo_map)
        nan = np.full(len(r.place_ids), math.nan)
        return Beliefs(r.place_ids, r.categories, r.probabilities, list(r.most_likely), nan, r.log_likelihood, r.novelty)


def load_model(path: Path, method: str) -> LoadedModel:
    """The model at ``path``, which must be a ``method`` model file."""
    if method not in METHODS:
        raise ModelLoadError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    path = Path(path)
    if not path.exists():
        raise ModelLoadError(f"{path}: no such model file")
    if not path.is_file():
        kind = "a directory" if path.is_dir() else "not a regular file (a device, pipe or socket)"
        raise ModelLoadError(f"{path}: is {kind}, not a model file")
    try:
        if method == "template":
            from topo_spn.models.template_model import TemplateModel

            return LoadedModel(TemplateModel.load(path), method)
        from topo_spn.models.place_grid_model import PlaceGridModel

        return LoadedModel(PlaceGridModel.load(path), method)
    except (ValueError, OSError) as exc:  # the file formats' errors are ValueErrors
        raise ModelLoadError(f"{path}: not a usable {method} model: {exc}") from exc
