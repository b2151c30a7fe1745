"""The place-grid method's registry entry (:mod:`topo_spn.models.registry`): its model
file behind :class:`~topo_spn.models.loading.InferenceModel`, its training from the train
command's maps, its summary line and its wrapping for the evaluation."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.loading import Beliefs, TrainedModelAdapter
from topo_spn.models.place_grid.model import PlaceGridConfig, PlaceGridModel, PlaceGridSettings, default_settings_path
from topo_spn.models.registry import TrainInputs, module_entry
from topo_spn.models.superseded import StopCheck

if TYPE_CHECKING:
    from topo_spn.evaluation.methods import PlaceMethod


class PlaceGridInferenceModel(TrainedModelAdapter):
    """A place-grid model answering in :class:`Beliefs`; it has no per-place novelty (NaN)
    and no partitions or randomness (``partitions``/``seed`` are ignored); its inference is one
    short pass, never abandoned (``should_stop`` is not asked)."""

    model: PlaceGridModel
    method: ClassVar[str] = "place_grid"
    model_class: ClassVar[type] = PlaceGridModel

    def infer(
        self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = 0, should_stop: StopCheck | None = None
    ) -> Beliefs:
        r = self.model.infer(topo_map)
        nan = np.full(len(r.place_ids), math.nan)
        return Beliefs(r.place_ids, r.categories, r.probabilities, list(r.most_likely), nan, r.log_likelihood, r.novelty)


def train(inputs: TrainInputs, config: PlaceGridConfig) -> PlaceGridModel:
    """The grid SPN of ``inputs.maps``."""
    return PlaceGridModel.train(inputs.maps, config, category_set=inputs.category_set.name, progress=inputs.progress)


def describe(model: PlaceGridModel) -> list[str]:
    """The grid SPN's training log-likelihood."""
    return [f"  grid SPN log-likelihood per map {model.history[0]:9.4f} -> {model.history[-1]:9.4f}"]


def evaluation(model: PlaceGridModel) -> list[PlaceMethod]:
    """The grid SPN's marginals decoded by argmax, like the baselines'."""
    from topo_spn.evaluation.methods import BaselineMethod  # not at load time: the node needs no evaluation code

    return [BaselineMethod(model)]


ENTRY = module_entry(__name__, "place_grid", PlaceGridInferenceModel.load, PlaceGridSettings.from_yaml)
