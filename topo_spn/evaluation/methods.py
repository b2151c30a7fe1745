"""The methods under evaluation behind one interface.

``predict(topo_map, lam[B, N, C]) -> [B, N]`` category indices for a batch of evidence over
one map's structure, and ``novelty(topo_map, labels[B, N]) -> [B]`` a score of full
labellings, higher = more novel (only its ranking matters: it feeds AUROC). A registered
method (:mod:`topo_spn.models.registry`) enters through :func:`registered_methods`, wrapped
as its registry entry says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.map_evidence import label_evidence
from topo_spn.models.registry import TrainInputs, get_method
from topo_spn.models.template.config import Beliefs
from topo_spn.models.template.instance_spn import Mixing
from topo_spn.models.template.model import DEFAULT_SEED, TemplateModel

CHUNK = 32  # evidence rows per instance-SPN call (bounds memory on big maps)


class PlaceMethod(Protocol):
    name: str
    model: object
    novelty_measure: str  # methods of one model with equal measures share their novelty scores

    def predict(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray: ...

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray: ...


class MarginalModel(Protocol):
    """The baselines' interface (:mod:`topo_spn.models.baselines`), which the place-grid SPN offers too."""

    @property
    def name(self) -> str: ...

    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray: ...

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray: ...


def registered_methods(name: str, inputs: TrainInputs, config: Any) -> list[PlaceMethod]:
    """Registered method ``name`` trained on ``inputs`` with its model settings ``config``,
    wrapped for the evaluation as its registry entry says."""
    entry = get_method(name)
    return entry.evaluation(entry.train(inputs, config))


@dataclass(frozen=True)
class BaselineMethod:
    """A model's marginals decoded per place by argmax: the baselines, and the place-grid
    SPN (which offers the same ``marginals`` / ``novelty`` interface)."""

    model: MarginalModel

    novelty_measure: str = "the model's own"

    @property
    def name(self) -> str:
        return self.model.name

    def predict(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        return self.model.marginals(topo_map, lam).argmax(axis=2)

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        return self.model.novelty(topo_map, labels)


@dataclass(frozen=True)
class TemplateMethod:
    """The template model: per-place argmax of its map-wide BP beliefs (``beliefs="map"``,
    the default) or of the instance SPN's marginals (``"partitions"``, mixed as ``mixing``
    says, see :meth:`~topo_spn.models.template.instance_spn.InstanceSPN.query`), or the MPE
    completion (``mpe``).

    Novelty of a full labelling, per place (only its order matters for AUROC): with map-wide
    beliefs the negative pseudo-log-likelihood ``-mean_v log P(x_v | rest)`` under the
    product of the partitions (:meth:`~topo_spn.models.template.map_beliefs.MapBP.pseudo_log_likelihood`),
    which compares each place with every template context it lies in; otherwise the
    instance SPN's ``-log S / n`` (the calibrated score is a monotone function of it)."""

    model: TemplateModel
    mpe: bool = False
    beliefs: Beliefs = "map"
    mixing: Mixing = "prior"
    partitions: int | None = None
    seed: int = DEFAULT_SEED

    @property
    def name(self) -> str:
        if self.mpe:
            return "template (MPE)"
        if self.beliefs == "map":
            return "template (map BP)"
        return f"template ({'prior mix' if self.mixing == 'prior' else 'posterior'})"

    @property
    def novelty_measure(self) -> str:
        """Methods of one model with equal measures share their novelty scores."""
        return "pseudo-likelihood" if self.beliefs == "map" and not self.mpe else "log S"

    def predict(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        spn = self.model.instance(topo_map, self.partitions, self.seed)  # one structure lookup per map
        bp = self.model.map_bp(topo_map, self.partitions, self.seed) if self.beliefs == "map" and not self.mpe else None
        out = []
        for chunk in torch.from_numpy(lam).to(torch.float32).split(CHUNK):
            if self.mpe:
                out.append(spn.mpe(chunk).assignment.numpy())
            elif bp is not None:
                out.append(bp.beliefs(chunk).marginals.argmax(dim=2).numpy())
            else:
                out.append(spn.query(chunk, self.mixing).marginals.argmax(dim=2).numpy())
        return np.concatenate(out)

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        labelled = np.maximum((labels >= 0).sum(axis=1), 1)
        if self.novelty_measure == "pseudo-likelihood":
            bp = self.model.map_bp(topo_map, self.partitions, self.seed)
            values = bp.pseudo_log_likelihood(torch.from_numpy(labels)).double().numpy()
            return -np.nansum(values, axis=1) / labelled
        spn = self.model.instance(topo_map, self.partitions, self.seed)
        lam = label_evidence(labels, len(self.model.categories))
        log_value = spn.log_likelihood(torch.from_numpy(lam).to(torch.float32)).double().numpy()
        return -log_value / labelled
