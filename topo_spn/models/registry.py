"""The inference methods by name: how to load, train and evaluate a model of each.

The train and eval commands, :func:`~topo_spn.models.loading.load_model` (and so the
inference node) and the evaluation look a method up here instead of comparing its name,
so that they treat every method alike.

Adding a method is one new package plus one registry line: the package's ``method``
module defines its :class:`MethodEntry`, and :data:`BUILTIN` names where it lies. For
example::

    # topo_spn/models/majority/method.py, beside its default_settings_path, train,
    # describe and evaluation functions
    ENTRY = module_entry(__name__, "majority", MajorityInference.load, MajoritySettings.from_yaml)

    # here, in BUILTIN
    "majority": "topo_spn.models.majority.method:ENTRY",

Entries are imported only when first looked up, so that naming the methods (the node's
parameter choices, the commands' options) loads no model code. :func:`register` adds an
entry at run time (a plug-in, a test), :func:`unregister` takes it out again.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from topo_spn.models.errors import ModelError

if TYPE_CHECKING:
    from topo_spn.evaluation.methods import PlaceMethod
    from topo_spn.graph.categories import CategorySet
    from topo_spn.graph.topo_map import TopoMap
    from topo_spn.models.loading import InferenceModel
    from topo_spn.models.template.config import DataSettings

BUILTIN: dict[str, str] = {
    "template": "topo_spn.models.template.method:ENTRY",
    "place_grid": "topo_spn.models.place_grid.method:ENTRY",
}


class UnknownMethodError(ModelError, ValueError):
    """No method of that name is registered."""


class MethodSettings(Protocol):
    """A method's settings file: the ``data`` section every method shares, its own ``model``."""

    @property
    def data(self) -> DataSettings: ...

    @property
    def model(self) -> Any: ...


class TrainedModel(Protocol):
    """What the train command needs of a freshly trained model."""

    @property
    def categories(self) -> Sequence[str]: ...

    def save(self, path: Path) -> None: ...


@dataclass(frozen=True)
class TrainInputs:
    """The training maps (labels already in ``category_set``) and what some methods also use:
    ``sequences``, the whole sequences of the maps (grids included), are given only when
    the method's :attr:`MethodEntry.classifier_novelty` was asked for."""

    maps: list[TopoMap]
    category_set: CategorySet
    progress: bool
    sequences: list | None = None


@dataclass(frozen=True)
class MethodEntry:
    """One method. ``load`` reads a model file for inference (raising ``ValueError`` or
    ``OSError`` when it is not usable); ``read_settings`` a settings file, whose ``model``
    section ``train`` takes; ``describe`` gives the train command's summary lines of a
    trained model; ``evaluation`` wraps a trained model as the evaluation's methods
    (:class:`~topo_spn.evaluation.methods.PlaceMethod`). ``classifier_novelty``: whether
    ``train --classifier-novelty`` applies (the method then gets the sequences)."""

    name: str
    load: Callable[[Path], InferenceModel]
    read_settings: Callable[[Path], MethodSettings]
    default_settings_path: Callable[[], Path]
    train: Callable[[TrainInputs, Any], TrainedModel]
    describe: Callable[[Any], list[str]]
    evaluation: Callable[[Any], list[PlaceMethod]]
    classifier_novelty: bool = False


def module_entry(module_name: str, name: str, load: Callable[[Path], InferenceModel], read_settings: Callable[[Path], MethodSettings], **options: Any) -> MethodEntry:
    """The entry of a method module ``module_name`` that defines the conventional functions
    ``default_settings_path``, ``train``, ``describe`` and ``evaluation`` (see
    :class:`MethodEntry`): a method declares its entry in one line instead of wiring each."""
    module = importlib.import_module(module_name)
    functions = {field: getattr(module, field) for field in ("default_settings_path", "train", "describe", "evaluation")}
    return MethodEntry(name=name, load=load, read_settings=read_settings, **functions, **options)


_registry: dict[str, MethodEntry | str] = dict(BUILTIN)


def method_names() -> tuple[str, ...]:
    """The registered methods, built-in ones first."""
    return tuple(_registry)


def get_method(name: str) -> MethodEntry:
    """The entry of method ``name`` (imported on first use)."""
    if name not in _registry:
        raise UnknownMethodError(f"unknown method {name!r}; use one of {', '.join(_registry)}")
    entry = _registry[name]
    if isinstance(entry, str):
        module, attribute = entry.split(":")
        entry = _registry[name] = getattr(importlib.import_module(module), attribute)
    return entry


def register(entry: MethodEntry) -> None:
    """Add ``entry`` under its name; a name that is taken is refused (unregister it first)."""
    if entry.name in _registry:
        raise ModelError(f"method {entry.name!r} is already registered")
    _registry[entry.name] = entry


def unregister(name: str) -> None:
    """Take method ``name`` out again."""
    get_method(name)  # raises for an unknown name
    del _registry[name]
