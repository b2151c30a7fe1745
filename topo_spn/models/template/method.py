"""The template method's registry entry (:mod:`topo_spn.models.registry`): its model
file behind :class:`~topo_spn.models.loading.InferenceModel`, its training from the train
command's maps, its summary lines and its variants under evaluation."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.loading import Beliefs, TrainedModelAdapter
from topo_spn.models.registry import TrainInputs, module_entry
from topo_spn.models.superseded import StopCheck
from topo_spn.models.template.config import TemplateConfig, TrainingSettings, default_settings_path
from topo_spn.models.template.model import TemplateModel

if TYPE_CHECKING:
    from topo_spn.evaluation.methods import PlaceMethod


class TemplateInferenceModel(TrainedModelAdapter):
    """A template model answering in :class:`Beliefs` (its MPE completion and per-place novelty included)."""

    model: TemplateModel
    method: ClassVar[str] = "template"
    model_class: ClassVar[type] = TemplateModel

    def infer(
        self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = 0, should_stop: StopCheck | None = None
    ) -> Beliefs:
        r = self.model.infer(topo_map, partitions=partitions, seed=seed, should_stop=should_stop)
        return Beliefs(r.place_ids, r.categories, r.marginals, r.most_likely(), r.place_novelty, r.log_likelihood, r.novelty)

    def upkeep(self) -> bool:
        return self.model.upkeep()


def train(inputs: TrainInputs, config: TemplateConfig) -> TemplateModel:
    """The template model of ``inputs.maps``; with ``inputs.sequences`` its novelty is also
    calibrated for place-classifier evidence (one classifier per calibration fold)."""
    soft_evidence = None
    if inputs.sequences is not None:
        from topo_spn.mapping.classifier_evidence import held_out_classifier_evidence  # the classifier only when asked for

        soft_evidence = held_out_classifier_evidence(inputs.sequences, inputs.maps, inputs.category_set)
    return TemplateModel.train(
        inputs.maps, config, category_set=inputs.category_set.name, progress=inputs.progress, soft_evidence=soft_evidence
    )


def describe(model: TemplateModel) -> list[str]:
    """Each template SPN's training log-likelihood, and the novelty calibrations' references."""
    lines = [
        f"  {name:16s} log-likelihood per occurrence {history[0]:9.4f} -> {history[-1]:9.4f}"
        for name, history in model.history.items()
    ]
    for label, calibration in (("", model.calibration), (" (classifier evidence)", model.soft_calibration)):
        reference = calibration.reference
        if reference.size:
            median = float(reference[reference.size // 2])
            lines.append(f"  novelty calibration{label}: per-place log-likelihood of {reference.size} maps, median {median:.4f}")
    return lines


def evaluation(model: TemplateModel) -> list[PlaceMethod]:
    """Map-wide BP beliefs, the instance SPN's prior-mixed and exact posterior marginals, and MPE."""
    from topo_spn.evaluation.methods import TemplateMethod  # not at load time: the node needs no evaluation code

    return [
        TemplateMethod(model, beliefs="map"),
        TemplateMethod(model, beliefs="partitions", mixing="prior"),
        TemplateMethod(model, beliefs="partitions", mixing="posterior"),
        TemplateMethod(model, mpe=True),
    ]


ENTRY = module_entry(__name__, "template", TemplateInferenceModel.load, TrainingSettings.from_yaml, classifier_novelty=True)
