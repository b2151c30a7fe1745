"""The place-grid method (thesis 4.2): one random-decomposition SPN over the cells of a
fixed grid onto which every map is projected, optionally rotation-invariant (4.2.2).

    model = PlaceGridModel.train(maps, PlaceGridConfig())     # maps: TopoMaps in class labels
    model.save("model.tspn"); model = PlaceGridModel.load("model.tspn")
    result = model.infer(topo_map)                             # probabilities, MPE, novelty, ...

* Likelihood: log S of the map's grid. With k > 1 orientations the root is the thesis' max
  node over the k rotated copies (``combine: max``, the default) or a uniform mixture
  (``combine: mixture``); all copies are one batched SPN call [B * k, cells, states].
* Completion: thesis MPE of the grid given the observed cells, in the orientation the root
  chose; each place takes its cell's state (the inverse projection), so the completed grid
  fills in the topological map. Per-place probabilities are the cell's posterior marginals
  over the classes, renormalised without the unknown value (the place exists; the question
  is which class it is).
* Training uses upright grids only: the training maps are assumed aligned with each other
  (as the Stockholm floors are); rotation invariance is a property of inference, so a
  trained model can be used with any k (:meth:`PlaceGridModel.with_rotation`).
* Novelty: :mod:`topo_spn.models.novelty`'s calibrated score of log S per observed cell
  (cells whose indicator row is not all ones, empty cells included), with the fully
  labelled training maps as reference.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from topo_spn.config_files import find_config
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.map_evidence import category_permutation, informed_places, label_evidence, observed_categories
from topo_spn.models.novelty import NoveltyCalibration
from topo_spn.models.place_grid.projection import (
    OUTSIDE,
    CellStates,
    GridSpec,
    PlaceGrid,
    PlaceGridError,
    category_rows,
    place_rows,
    project_map,
)
from topo_spn.models.place_grid.rotation import Combine, combine_orientations, project_orientations, stack_evidence
from topo_spn.models.template.config import (
    DataSettings,
    as_mapping,
    check_keys,
    read_settings_file,
    settings_sections,
)
from topo_spn.spn import (
    SPN,
    Archive,
    FitConfig,
    SPNShape,
    fit,
    read_archive,
    spn_from_state,
    spn_to_state,
    write_archive,
)

MODEL_KIND = "topo_spn.place_grid_model"
MODEL_KIND_VERSION = 1


GRID_SHAPE = SPNShape(depth=3, num_decompositions=4, num_sums=4, num_input_mixtures=3)
"""The grid SPN's default random-decomposition structure (config/training/place_grid.yaml
says how it was chosen); its variables (cells) and states (classes + unknown) follow from
the grid and the data."""


@dataclass(frozen=True)
class PlaceGridConfig:
    """The place-grid model's settings (the ``model`` section of ``config/training/place_grid.yaml``).

    Attributes:
        grid: rows, columns and resolution (thesis: 15 x 10 at 1.5 m).
        structure: the grid SPN's structure.
        seed: seed of the grid SPN's structure and initial weights (files and settings keep
            it in the ``structure`` section, beside the shape it seeds).
        fit: how the SPN is trained (``progress`` is set at run time).
        orientations: k of the rotation-invariant SPN; 1 is the plain grid SPN of the
            thesis' experiments.
        combine: the root over orientations, ``max`` (thesis) or ``mixture``.
        unknown: the unknown class' name in the maps' category sets: its places, like
            empty cells, take the unknown value.
    """

    grid: GridSpec = field(default_factory=GridSpec)
    structure: SPNShape = GRID_SHAPE
    fit: FitConfig = field(
        default_factory=lambda: FitConfig(method="soft_em", epochs=30, smoothing=1.0, batch_size=256, progress=False)
    )
    orientations: int = 1
    combine: Combine = "max"
    unknown: str = "UN"
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.orientations, int) or isinstance(self.orientations, bool) or self.orientations < 1:
            raise PlaceGridError(f"orientations must be a positive int, got {self.orientations!r}")
        if self.combine not in ("max", "mixture"):
            raise PlaceGridError(f"combine must be 'max' or 'mixture', got {self.combine!r}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<dict>") -> PlaceGridConfig:
        """From the YAML layout ``{grid: {...}, structure: {..., seed}, fit: {...}, orientations,
        combine, unknown}``; unknown keys are errors (a typo must not fall back to a default)."""
        sections = {"grid": GridSpec, "fit": FitConfig}
        data = as_mapping(data, source, PlaceGridError)
        check_keys(data, {f.name for f in dataclasses.fields(cls)} - {"seed"}, source, PlaceGridError)
        try:
            for name, kind in sections.items():
                if name in data:
                    values = as_mapping(data[name], f"{source}: {name}", PlaceGridError)
                    check_keys(values, {f.name for f in dataclasses.fields(kind)} - {"progress"}, f"{source}: {name}", PlaceGridError)
                    data[name] = kind(**values, **({"progress": False} if kind is FitConfig else {}))
            if "structure" in data:
                values = as_mapping(data["structure"], f"{source}: structure", PlaceGridError)
                check_keys(values, {f.name for f in dataclasses.fields(SPNShape)} | {"seed"}, f"{source}: structure", PlaceGridError)
                data["seed"] = values.pop("seed", 0)
                data["structure"] = dataclasses.replace(GRID_SHAPE, **values)
            return cls(**data)
        except (TypeError, ValueError) as exc:  # PlaceGridError included: add the source
            raise PlaceGridError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """JSON/YAML-ready form (the model file stores it)."""
        data = dataclasses.asdict(self)
        data["fit"].pop("progress")
        data["structure"]["seed"] = data.pop("seed")
        return data


@dataclass(frozen=True)
class PlaceGridSettings:
    """The content of ``config/training/place_grid.yaml``: ``data`` (category set, whether
    unknown-class places are dropped: the template method's :class:`DataSettings`) and ``model``."""

    data: DataSettings = field(default_factory=DataSettings)
    model: PlaceGridConfig = field(default_factory=PlaceGridConfig)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> PlaceGridSettings:
        raw = read_settings_file(path, "place-grid settings", PlaceGridError)
        data, model = settings_sections(raw, str(path), PlaceGridError)
        return cls(data, PlaceGridConfig.from_dict(model, f"{path}: model"))


def default_settings_path() -> Path:
    """``config/training/place_grid.yaml`` of the checkout or the installed package
    (raises :class:`topo_spn.config_files.ConfigNotFoundError` when neither has it)."""
    return find_config("training/place_grid.yaml")


@dataclass(frozen=True)
class GridCompletion:
    """Answers for a batch of grids: thesis MPE ``assignment`` [B, cells] and posterior
    ``marginals`` [B, cells, states]."""

    assignment: np.ndarray
    marginals: np.ndarray


@dataclass(frozen=True)
class PlaceGridInference:
    """What :meth:`PlaceGridModel.infer` says about one map (``topo_map.arrays()`` order).

    Attributes:
        place_ids: [N] place ids.
        categories: the model's categories (the training maps'), columns of ``probabilities``.
        probabilities: [N, C] P(category | evidence) of each place's cell; one-hot for a
            clamped place, the place's own normalised evidence where the window does not
            cover it.
        most_likely: [N] the place's category in the MPE completion (a clamped place keeps
            its category, even where it lost its cell to a collision); ``None`` where the
            window does not cover the place (or the MPE says unknown and the unknown class is
            not a category).
        covered: [N] whether the grid window covers the place.
        log_likelihood: log S of the map's evidence (the root: max/mixture over orientations).
        novelty: calibrated score in [0, 1] of log S per observed cell (NaN: nothing observed).
        orientation: index j of the orientation the root chose (the map turned by -2 pi j / k).
        grid: the map's query grid in that orientation.
        cell_mpe: [cells] MPE state of every cell; ``cell_marginals`` [cells, states].
    """

    place_ids: np.ndarray
    categories: tuple[str, ...]
    probabilities: np.ndarray
    most_likely: tuple[str | None, ...]
    covered: np.ndarray
    log_likelihood: float
    novelty: float
    orientation: int
    grid: PlaceGrid
    cell_mpe: np.ndarray
    cell_marginals: np.ndarray

    def completed(self, topo_map: TopoMap) -> TopoMap:
        """A copy of ``topo_map`` in which every place without a category takes its MPE class:
        grid completion filling in the topological map."""
        done = topo_map.copy()
        for place, name in zip(list(done.places.values()), self.most_likely):
            if place.category is None and name is not None:
                done.update_place(Place(place.id, place.x, place.y, place.placeholder, name, place.evidence))
        return done


@dataclass(frozen=True)
class _Answers:
    """Per evidence row: root value and orientation, the chosen grid and its completion."""

    log_likelihood: np.ndarray  # [B]
    orientation: np.ndarray  # [B]
    grids: list[PlaceGrid]
    completion: GridCompletion


class PlaceGridModel:
    """A trained place-grid SPN with its configuration, training history and calibration."""

    name = "place grid SPN"  # its row in evaluation tables

    def __init__(
        self,
        config: PlaceGridConfig,
        categories: Sequence[str],
        spn: SPN,
        history: Sequence[float] = (),
        calibration: NoveltyCalibration | None = None,
        category_set: str = "",
    ) -> None:
        self.categories = tuple(categories)
        states = _cell_states(self.categories, config.unknown)
        if spn.num_vars != config.grid.num_cells or spn.num_states != states.num_states:
            raise PlaceGridError(
                f"an SPN over {spn.num_vars} variables x {spn.num_states} states does not fit a "
                f"{config.grid.num_cells}-cell grid with {states.num_states} states"
            )
        self.config = config
        self.states = states
        self.lookup = states.lookup(self.categories)  # state of each category
        self._state_names = {int(state): name for name, state in zip(self.categories, self.lookup)}
        self.spn = spn.eval()
        self._weights = self.spn.frozen_log_weights()
        self.history = [float(h) for h in history]
        self.calibration = calibration or NoveltyCalibration(np.zeros(0))
        self.category_set = category_set

    # ------------------------------------------------------------------ training
    @classmethod
    def train(
        cls,
        maps: Sequence[TopoMap],
        config: PlaceGridConfig | None = None,
        category_set: str = "",
        progress: bool = False,
    ) -> PlaceGridModel:
        """Fit the grid SPN on the upright grids of the labelled ``maps`` (one category
        tuple for all, e.g. ``CategorySet.apply`` output), then calibrate novelty on them."""
        config = config or PlaceGridConfig()
        if not maps:
            raise PlaceGridError("training needs at least one map")
        categories = tuple(maps[0].categories)
        if bad := [i for i, m in enumerate(maps) if tuple(m.categories) != categories]:
            raise PlaceGridError(f"maps {bad[:5]} have categories other than {list(categories)}")
        states = _cell_states(categories, config.unknown)
        spn = SPN(config.structure.config(config.grid.num_cells, states.num_states, config.seed))
        lam = torch.as_tensor(np.stack([project_map(m, config.grid, states).evidence for m in maps]), dtype=spn.dtype)
        history = fit(spn, lam, dataclasses.replace(config.fit, progress=progress))
        model = cls(config, categories, spn, history, category_set=category_set)
        model.calibration = model.calibrate(maps)
        return model

    def calibrate(self, maps: Sequence[TopoMap]) -> NoveltyCalibration:
        """The novelty reference: log S per observed cell of each fully labelled map."""
        return NoveltyCalibration(self._per_observed_cell([self.project(m, as_query=False) for m in maps]))

    def with_rotation(self, orientations: int, combine: Combine | None = None) -> PlaceGridModel:
        """This model's SPN used with k orientations (rotation-invariant when k > 1); the
        novelty calibration stays the trained model's."""
        config = dataclasses.replace(self.config, orientations=orientations, combine=combine or self.config.combine)
        return PlaceGridModel(config, self.categories, self.spn, self.history, self.calibration, self.category_set)

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write one pickle-free model file atomically (:mod:`topo_spn.spn.io`)."""
        spn_meta, tensors = spn_to_state(self.spn)
        metadata = {
            "category_set": self.category_set,
            "config": self.config.to_dict(),
            "categories": list(self.categories),
            "history": self.history,
            "calibration": self.calibration.reference.tolist(),
            "spn": spn_meta,
        }
        tensors = {f"spn/{name}": t for name, t in tensors.items()}
        write_archive(path, Archive(MODEL_KIND, MODEL_KIND_VERSION, metadata, tensors))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PlaceGridModel:
        """Read a file written by :meth:`save`; raises a ``topo_spn.spn.SPNFormatError``
        (file) or :class:`PlaceGridError` (content)."""
        archive = read_archive(path, MODEL_KIND, MODEL_KIND_VERSION)
        meta = archive.metadata
        try:
            config = PlaceGridConfig.from_dict(meta["config"], str(path))
            spn = spn_from_state(meta["spn"], {k.removeprefix("spn/"): v for k, v in archive.tensors.items()})
            calibration = NoveltyCalibration(np.asarray(meta["calibration"], dtype=np.float64))
            return cls(config, meta["categories"], spn, meta["history"], calibration, str(meta.get("category_set", "")))
        except (KeyError, TypeError) as exc:
            raise PlaceGridError(f"{path}: malformed place-grid model metadata ({exc})") from None

    # ------------------------------------------------------------------ grid-level queries
    def project(self, topo_map: TopoMap, as_query: bool = True) -> list[PlaceGrid]:
        """The map's grid in each of the k orientations (``as_query``: see :func:`project_map`)."""
        k = self.config.orientations
        return project_orientations(topo_map, self.config.grid, self.states, k, as_query=as_query)

    def complete_grids(self, lam: Tensor | np.ndarray) -> GridCompletion:
        """Thesis MPE and posterior marginals of grid evidence [B, cells, states] (rows of
        ones = occluded cells)."""
        lam = self._tensor(lam)
        mpe = self.spn.mpe(lam, self._weights).assignment
        return GridCompletion(mpe.numpy(), self.spn.marginals(lam, self._weights).double().numpy())

    def root(self, grids: Sequence[Sequence[PlaceGrid]]) -> tuple[np.ndarray, np.ndarray]:
        """Root log value [B] and chosen orientation [B] of B maps' k-orientation grids."""
        lam = stack_evidence(grids, self.spn.dtype)
        with torch.inference_mode():
            per_copy = self.spn.log_likelihood(lam, self._weights).view(len(grids), -1)
            value, best = combine_orientations(per_copy, self.config.combine)
        return value.double().numpy(), best.numpy()

    def log_likelihood(self, maps: Sequence[TopoMap], as_query: bool = False) -> np.ndarray:
        """Root log S [B] of maps: of their full labelling (default) or of what a query
        observes (``as_query``)."""
        return self.root([self.project(m, as_query) for m in maps])[0]

    # ------------------------------------------------------------------ map-level inference
    def infer(self, topo_map: TopoMap, evidence: np.ndarray | None = None) -> PlaceGridInference:
        """Probabilities, MPE completion, log-likelihood and novelty of ``topo_map``.

        ``evidence`` [N, C] (:attr:`categories` order, ``arrays()`` place order) replaces the
        map's own evidence: one-hot rows clamp, rows of ones are inferred, other rows are
        likelihoods. By default the shared rule of :mod:`topo_spn.models.map_evidence` applies.
        A map of another category set raises :class:`~topo_spn.models.map_evidence.CategoryMismatchError`,
        as the template model's :meth:`~topo_spn.models.template.model.TemplateModel.infer` does.
        """
        category_permutation(tuple(topo_map.categories), self.categories)  # same category set?
        grids = self.project(topo_map, as_query=True)
        rows = place_rows(topo_map, self.states, as_query=True) if evidence is None else self._rows(evidence)
        answers = self._answer(grids, rows[None])
        grid, cell_mpe = answers.grids[0], answers.completion.assignment[0]
        cell_marginals = answers.completion.marginals[0]
        clamped = observed_categories(rows)
        place_states = np.where(clamped >= 0, clamped, grid.to_places(cell_mpe))
        observed = _observed_cells(grid.evidence)
        value = float(answers.log_likelihood[0])
        return PlaceGridInference(
            place_ids=topo_map.arrays().ids.copy(),
            categories=self.categories,
            probabilities=self._place_probabilities(grid, cell_marginals, rows),
            most_likely=tuple(self._state_names.get(int(s)) for s in place_states),
            covered=grid.place_cell != OUTSIDE,
            log_likelihood=value,
            novelty=self.calibration.score(value / observed) if observed else math.nan,
            orientation=int(answers.orientation[0]),
            grid=grid,
            cell_mpe=cell_mpe,
            cell_marginals=cell_marginals,
        )

    # ------------------------------------------------------------------ evaluation interface
    def marginals(self, topo_map: TopoMap, lam: np.ndarray) -> np.ndarray:
        """[B, N, C] class posteriors of the places for B evidence rows [B, N, C] over
        :attr:`categories`: the interface of :mod:`topo_spn.models.baselines`, so that the
        evaluation protocols can run this method beside the others."""
        grids = self.project(topo_map, as_query=True)
        rows = self._rows(lam)
        answers = self._answer(grids, rows)
        return np.stack(
            [
                self._place_probabilities(grid, marginals, r)
                for grid, marginals, r in zip(answers.grids, answers.completion.marginals, rows)
            ]
        )

    def novelty(self, topo_map: TopoMap, labels: np.ndarray) -> np.ndarray:
        """[B] -log S per observed cell of B labellings [B, N] (category indices, -1 =
        unlabelled) of the map: the baselines' interface (higher = more novel)."""
        lam = label_evidence(labels, len(self.categories))
        grids = self.project(topo_map, as_query=True)
        return -self._per_observed_cell([[g.with_place_evidence(r) for g in grids] for r in self._rows(lam)])

    # ------------------------------------------------------------------ helpers
    def _per_observed_cell(self, grids: Sequence[Sequence[PlaceGrid]]) -> np.ndarray:
        """[B] root log S per observed cell (of the chosen orientation) of B maps' grids."""
        value, best = self.root(grids)
        counts = np.array([_observed_cells(copies[j].evidence) for copies, j in zip(grids, best)])
        return value / np.maximum(counts, 1)

    def _answer(self, grids: Sequence[PlaceGrid], rows: np.ndarray) -> _Answers:
        """Root and completion, in the chosen orientation, of place rows [B, N, states]
        over one map's k orientation geometries."""
        copies = [[g.with_place_evidence(r) for g in grids] for r in rows]
        value, best = self.root(copies)
        chosen = [c[j] for c, j in zip(copies, best)]
        return _Answers(value, best, chosen, self.complete_grids(np.stack([g.evidence for g in chosen])))

    def _rows(self, lam: np.ndarray) -> np.ndarray:
        """Evidence [..., N, C] over :attr:`categories` -> place rows [..., N, states]."""
        lam = np.asarray(lam, dtype=np.float64)
        if lam.shape[-1] != len(self.categories) or not np.all(np.isfinite(lam)) or np.any(lam < 0):
            raise PlaceGridError(f"evidence must be finite, non-negative [..., N, {len(self.categories)}]")
        return category_rows(lam, self.states, self.lookup)

    def _place_probabilities(self, grid: PlaceGrid, cell_marginals: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """[N, C] over :attr:`categories`: the cell's posterior (renormalised: without the
        unknown value unless it is a category); a place with a clamped category, or outside
        the window, keeps its own normalised evidence (uniform when it has none)."""
        inferred = (grid.place_cell != OUTSIDE) & (observed_categories(rows) < 0)
        per_place = np.where(inferred[:, None], grid.to_places(cell_marginals, fill=0.0), rows)[:, self.lookup]
        total = per_place.sum(axis=1, keepdims=True)
        return np.where(total > 0, per_place / np.where(total > 0, total, 1.0), 1.0 / per_place.shape[1])

    def _tensor(self, lam: Tensor | np.ndarray) -> Tensor:
        return torch.as_tensor(lam, dtype=self.spn.dtype)


def _cell_states(categories: Sequence[str], unknown: str) -> CellStates:
    """Cell states of maps over ``categories``: their classes, then the unknown value."""
    return CellStates(tuple(c for c in categories if c != unknown), unknown)


def _observed_cells(evidence: np.ndarray) -> int:
    """Cells whose indicator row says something (empty cells included)."""
    return int(informed_places(evidence).sum())

