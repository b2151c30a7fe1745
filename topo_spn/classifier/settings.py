"""The place classifier's settings file, ``config/training/place_classifier.yaml``.

Same layout as the other methods' ``config/training`` files: ``data`` (the category set and
whether its unknown class is dropped: the template method's
:class:`~topo_spn.models.template.config.DataSettings`) and ``model``
(:class:`~topo_spn.classifier.model.ClassifierConfig`, scan settings under ``scan``).
Unknown keys are errors, so a typo never falls back to a default silently.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from topo_spn.classifier.errors import ClassifierError
from topo_spn.classifier.model import ClassifierConfig
from topo_spn.config_files import find_config
from topo_spn.models.template.config import DataSettings, read_settings_file, settings_sections


@dataclass(frozen=True)
class ClassifierSettings:
    """The content of a place classifier settings file. The unknown class is kept by
    default: a robot meets rooms outside the named classes (see :mod:`.samples`)."""

    data: DataSettings = field(default_factory=lambda: DataSettings(drop_unknown=False))
    model: ClassifierConfig = field(default_factory=ClassifierConfig)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> ClassifierSettings:
        """Parse ``path``; a malformed file raises :class:`ClassifierError` naming it."""
        raw = read_settings_file(path, "place classifier settings", ClassifierError)
        data, model = settings_sections(raw, str(path), ClassifierError)
        try:
            return cls(data, ClassifierConfig.from_dict(model))
        except ClassifierError as exc:  # ScanError (the scan settings) included
            raise ClassifierError(f"{path}: model: {exc}") from None


def default_settings_path() -> Path:
    """``config/training/place_classifier.yaml`` of the checkout or the installed package
    (raises :class:`topo_spn.config_files.ConfigNotFoundError` when neither has it)."""
    return find_config("training/place_classifier.yaml")
