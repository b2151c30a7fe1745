"""The template model file: one versioned, pickle-free archive (:mod:`topo_spn.spn.io`).

Header metadata: categories, category-set name, the full :class:`TemplateConfig`, each
template SPN's state (config + structure digest) under its template name, the novelty
calibrations (``soft_calibration`` may be absent: files written before it read as not
calibrated for soft evidence) and the training history. Tensors: each SPN's parameters as
``<template>/<parameter>``. Written atomically (temporary file + rename) by the engine.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from topo_spn.models.errors import ModelError
from topo_spn.models.novelty import NoveltyCalibration
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel, TemplateModelError
from topo_spn.spn.io import Archive, read_archive_as, spn_from_state, spn_to_state, write_archive

KIND = "topo_spn.template_model"
KIND_VERSION = 1


class TemplateFileError(ModelError, ValueError):
    """A template model file cannot be used: missing, corrupt, another kind or version, or
    inconsistent content. The message says which and names the file."""


def save_template_model(path: str | Path, model: TemplateModel) -> None:
    spns: dict[str, Any] = {}
    tensors = {}
    for name, spn in model.spns.items():
        meta, params = spn_to_state(spn)
        spns[name] = meta
        tensors.update({f"{name}/{key}": value for key, value in params.items()})
    metadata = {
        "categories": list(model.categories),
        "category_set": model.category_set,
        "config": model.config.to_dict(),
        "spns": spns,
        "calibration": model.calibration.reference.tolist(),
        "soft_calibration": model.soft_calibration.reference.tolist(),
        "history": model.history,
    }
    write_archive(path, Archive(KIND, KIND_VERSION, metadata, tensors))


def load_template_model(path: str | Path) -> TemplateModel:
    archive = read_archive_as(TemplateFileError, path, KIND, KIND_VERSION, "model")
    meta = archive.metadata
    try:
        config = TemplateConfig.from_dict(meta["config"], f"{path}")
        spns = {}
        for name, spn_meta in meta["spns"].items():
            prefix = f"{name}/"
            params = {k[len(prefix) :]: v for k, v in archive.tensors.items() if k.startswith(prefix)}
            spns[name] = spn_from_state(spn_meta, params)
        categories = tuple(str(c) for c in meta["categories"])
        for name, spn in spns.items():
            if spn.num_states != len(categories):
                raise TemplateModelError(f"SPN {name!r} has {spn.num_states} states for {len(categories)} categories")
        return TemplateModel(
            categories=categories,
            config=config,
            spns=spns,
            calibration=NoveltyCalibration(np.asarray(meta["calibration"], dtype=np.float64)),
            category_set=str(meta.get("category_set", "")),
            history={str(k): [float(x) for x in v] for k, v in meta.get("history", {}).items()},
            soft_calibration=NoveltyCalibration(np.asarray(meta.get("soft_calibration", []), dtype=np.float64)),
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise TemplateFileError(f"{path}: malformed template model metadata ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:  # the config's, the model's and SPNFormatError are ValueErrors
        raise TemplateFileError(f"{path}: inconsistent template model: {exc}") from None
