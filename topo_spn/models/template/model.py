"""The template method (thesis §4.3): template SPNs trained on partitions of labelled maps,
an instance SPN rebuilt for every map, and its answers.

    model = TemplateModel.train(maps, TemplateConfig())      # maps: TopoMaps in class labels
    model.save("model.tspn"); model = TemplateModel.load("model.tspn")
    result = model.infer(topo_map)                            # marginals, MPE, novelty, ...
    model.upkeep()                                            # between a growing map's revisions (optional)

Rebuilding the instance SPN for a map is partitioning plus index tensors; the template SPNs
(the weights) are shared and never re-trained. Each connected component of a map gets its
own mixture over the K partitions (an instance SPN per component, multiplied): otherwise
how well partition k tiles one component would decide how another is read. Partitions depend only on the map's
structure, so they are cached by structure: a map whose categories or evidence change
re-uses them, and only the SPN passes run. A map whose structure changed a little (the
usual update while a robot explores: a few places added) is partitioned incrementally from
the latest cached structure; its instance SPN re-uses that structure's answers for the
occurrences it kept and its map-wide BP starts from that structure's messages
(docs/design.md, "Growing maps"). Once repairs have packed it too loosely, the map is
partitioned afresh: by :meth:`TemplateModel.upkeep` between two revisions where the caller
has the time (the inference node does), else at the start of the next ``infer``, with the
same answers either way.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from topo_spn.graph.grown_components import grown_components
from topo_spn.graph.partition import PartitionSet, partition_graph
from topo_spn.graph.partition_update import structure_change, update_partitions
from topo_spn.graph.templates import PlaceGraph, template_list
from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.errors import ModelError
from topo_spn.models.map_evidence import (
    category_permutation,
    informed_places,
    map_evidence,
    observed_categories,
)
from topo_spn.models.novelty import NoveltyCalibration
from topo_spn.models.superseded import StopCheck, stop_if_asked
from topo_spn.models.template.config import Beliefs, TemplateConfig
from topo_spn.models.template.data import WeightedRows, occurrence_rows, place_graph
from topo_spn.models.template.factor import TemplateFactor
from topo_spn.models.template.instance_spn import InstanceSPN, Mixing
from topo_spn.models.template.map_beliefs import MapBP
from topo_spn.models.template.pattern_memo import PatternMemo
from topo_spn.spn.learning import fit
from topo_spn.spn.model import SPN, LogWeights
from topo_spn.spn.structure import SPNConfig

DEFAULT_SEED = 0
CACHE_SIZE = 16  # instance SPNs kept per model (distinct map structures / K / seeds) ...
# ... and at most this many places over all of them (the newest is always kept): each keeps
# its answers, gradient table and BP state, about 5 MB per 1,000 places with K = 40, so
# sixteen revisions of a growing 10,000-place map would hold 0.8 GB for nothing
CACHE_PLACES = 50_000
# A map whose structure is not cached is partitioned incrementally from the latest cached
# one (its previous revision, docs/design.md "Growing maps") when its changed and removed
# places are at most this share of its places (an unrelated map is partitioned afresh).
# Local repairs pack worse than Algorithm 1 on the whole map: grown from 39 to 139 places by
# 100 repairs, a floor had 49 occurrences per partition against 38 fresh (the six-place
# template covering 52 % of the places against 71 %). So a map is partitioned afresh once
# its occurrences per place exceed those of its last full partitioning by this share, and
# after this many repairs in a row in any case.
INCREMENTAL_SHARE = 0.1
PACKING_DRIFT = 0.05
FULL_REPARTITION_EVERY = 100


SoftEvidence = Callable[[Sequence[int], Sequence[int]], list[np.ndarray]]
"""``(training map indices, held-out map indices) -> soft evidence [N, C] of each held-out
map`` (model category order, ``arrays()`` order; rows of ones where a place has none)."""


class TemplateModelError(ModelError, ValueError):
    """Training data or a query the model cannot use (no maps, mixed categories, bad evidence)."""


@dataclass(frozen=True)
class TemplateInference:
    """What the template method says about one map (arrays in ``topo_map.arrays()`` order).

    Attributes:
        place_ids: [N] place ids.
        categories: the model's categories (columns of ``marginals``).
        marginals: [N, C] ``P(category | evidence)``; observed places one-hot. By default
            (``beliefs="map"``) the map-wide beliefs of loopy BP with the template SPNs as
            factors (:mod:`topo_spn.models.template.map_beliefs`); with ``beliefs="partitions"``,
            ``mixing="prior"`` averages the K partitions' own exact marginals and
            ``"posterior"`` gives the instance SPN's exact marginal.
        mpe: [N] category index of each place in the MPE completion (thesis MPE: max-product
            over places and the SPN's hidden variables, partition included; observed places
            keep their category). Not necessarily the argmax of the marginals.
        log_likelihood: ``log S(e)``, nats (0 for a map without evidence).
        per_place_log_likelihood: the novelty's measure: ``log S(e) / n`` over the n places
            with evidence; where some places have soft evidence and others an observed
            category, ``log S`` of the observed categories alone over their number (soft
            rows marginalised). Why: ``calibration`` ranks it among maps with observed
            categories, and soft rows (a place classifier's likelihoods) put ``log S`` on
            another scale; ranked anyway, every classifier-fed map read 0.000. A map whose
            evidence is all soft is ranked instead among maps with a classifier's evidence
            (``soft_calibration``, see :meth:`train`); neither one labelling (the MPE: the
            demo floor -0.61 nats per place against -0.78 to -0.93 for its training floors)
            nor labellings drawn from ``P(x | evidence)`` (-0.70) are on the labelled maps'
            scale.
        novelty: calibrated score in [0, 1] of ``per_place_log_likelihood``, see
            :mod:`topo_spn.models.novelty`; NaN without evidence, or for soft evidence when
            the model has no ``soft_calibration``.
        place_novelty: [N] ``-log P(observed category | rest of the map)``, nats; NaN for
            places without an observed category.
        partitions: K of the instance SPN.
    """

    place_ids: np.ndarray
    categories: tuple[str, ...]
    marginals: np.ndarray
    mpe: np.ndarray
    log_likelihood: float
    per_place_log_likelihood: float
    novelty: float
    place_novelty: np.ndarray
    partitions: int

    def most_likely(self) -> list[str]:
        """Category names of the MPE completion."""
        return np.asarray(self.categories, dtype=object)[self.mpe].tolist()  # one gather: 5x a loop at 10,000 places


@dataclass
class TemplateModel:
    """Template SPNs (one per template name), their categories and the novelty calibrations
    (``calibration`` for maps with observed categories, ``soft_calibration`` for maps whose
    evidence is all a place classifier's; empty: not calibrated, NaN scores)."""

    categories: tuple[str, ...]
    config: TemplateConfig
    spns: dict[str, SPN]
    calibration: NoveltyCalibration
    category_set: str = ""
    history: dict[str, list[float]] = field(default_factory=dict)
    soft_calibration: NoveltyCalibration = field(default_factory=lambda: NoveltyCalibration(np.zeros(0)))
    _weights: dict[str, LogWeights] = field(default_factory=dict, init=False, repr=False)
    _factors: dict[str, TemplateFactor] = field(default_factory=dict, init=False, repr=False)
    _memos: dict[str, PatternMemo] = field(default_factory=dict, init=False, repr=False)
    _cache: OrderedDict = field(default_factory=OrderedDict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.categories = tuple(self.categories)
        for spn in self.spns.values():
            spn.eval()
        self._weights = {name: spn.frozen_log_weights() for name, spn in self.spns.items()}
        self._factors = {name: TemplateFactor.of(spn, self._weights[name]) for name, spn in self.spns.items()}
        self._memos = {name: PatternMemo(spn.num_states) for name, spn in self.spns.items()}
        missing = [t for t in self.config.templates if t not in self.spns]
        if missing:
            raise TemplateModelError(f"no SPN for template(s) {missing}")

    # ------------------------------------------------------------------ training
    @classmethod
    def train(
        cls,
        maps: Sequence[TopoMap],
        config: TemplateConfig | None = None,
        category_set: str = "",
        progress: bool = True,
        soft_evidence: SoftEvidence | None = None,
    ) -> TemplateModel:
        """Partition every map ``config.train_partitions`` times, gather each template's
        occurrence assignments (with mirrored orders) and fit one SPN per template; then
        calibrate the novelty score, cross-fitted over ``config.calibration_folds`` folds of
        the maps (see :class:`TemplateConfig`). Templates that never occur in the training
        maps are left out of the model (``model.config.templates``).

        ``soft_evidence`` (optional) also calibrates the score for maps whose evidence is a
        place classifier's (``soft_calibration``): per fold it gives the held-out maps' soft
        evidence from what the training maps allow (e.g. a classifier trained on their
        sequences), and the held-out maps' measure under it is the reference.

        ``maps`` must share one category tuple (e.g. ``CategorySet.apply`` output).
        """
        config = config or TemplateConfig()
        model = cls._fit(maps, config, category_set, progress)
        folds = config.calibration_folds
        everything = list(range(len(maps)))
        if folds < 2 or len(maps) < folds:
            model.calibration = model.calibrate(maps, progress=progress)
            if soft_evidence is not None:
                model.soft_calibration = model.calibrate(maps, evidence=soft_evidence(everything, everything))
            return model
        values, soft_values = [], []
        for fold in tqdm(range(folds), desc="novelty calibration (cross-fitted)", unit="fold", disable=not progress):
            held_out = [i for i in everything if i % folds == fold]
            rest = [i for i in everything if i % folds != fold]
            fitted = cls._fit([maps[i] for i in rest], config, category_set, False)
            values.extend(fitted.calibrate([maps[i] for i in held_out]).reference)
            if soft_evidence is not None:
                soft_values.extend(fitted.calibrate([maps[i] for i in held_out], evidence=soft_evidence(rest, held_out)).reference)
        model.calibration = NoveltyCalibration(np.array(values))
        model.soft_calibration = NoveltyCalibration(np.array(soft_values))
        return model

    @classmethod
    def _fit(cls, maps: Sequence[TopoMap], config: TemplateConfig, category_set: str, progress: bool) -> TemplateModel:
        """The template SPNs trained on ``maps``, without a novelty calibration."""
        if not maps:
            raise TemplateModelError("training needs at least one map")
        categories = tuple(maps[0].categories)
        if bad := [i for i, m in enumerate(maps) if tuple(m.categories) != categories]:
            raise TemplateModelError(f"maps {bad[:5]} have categories other than {list(categories)}")
        templates = template_list(config.templates)
        rng = np.random.default_rng(config.seed)
        found: dict[str, list[WeightedRows]] = {t.name: [] for t in templates}
        for topo_map in tqdm(maps, desc="partitioning maps", unit="map", disable=not progress):
            found_rows = occurrence_rows(topo_map, categories, templates, config.train_partitions, rng)
            for name, rows in found_rows.items():
                found[name].append(rows)
        # A template that never occurs (no isolated place in any training map, or a path
        # template behind a star that leaves no paths) has nothing to learn: it is left out
        # of the model, and its would-be occurrences go to the templates after it.
        used = [t for t in templates if sum(r.weights.sum() for r in found[t.name]) > 0]
        if not used or used[-1].name != "singleton":
            raise TemplateModelError("the training maps have no places")
        config = replace(config, templates=tuple(t.name for t in used))
        spns, history = {}, {}
        bar = tqdm(used, desc="training template SPNs", unit="SPN", disable=not progress)
        for i, template in enumerate(bar):
            data = WeightedRows.merge(found[template.name], template.size)
            bar.set_postfix(template=template.name, distinct_rows=data.rows.shape[0])
            spn = SPN(
                SPNConfig(
                    num_vars=template.size,
                    num_states=len(categories),
                    seed=config.seed + i,
                    **config.spn.for_categories(len(categories)),
                )
            )
            history[template.name] = fit(
                spn, torch.from_numpy(data.rows), replace(config.fit, progress=progress), torch.from_numpy(data.weights)
            )
            spns[template.name] = spn
        return cls(categories, config, spns, NoveltyCalibration(np.zeros(0)), category_set, history)

    def calibrate(
        self, maps: Sequence[TopoMap], progress: bool = False, evidence: Sequence[np.ndarray] | None = None
    ) -> NoveltyCalibration:
        """The novelty reference: per-place log-likelihood of each map's evidence, or of
        ``evidence[i]`` for map i (as :meth:`infer` measures it)."""
        values = []
        rows = [None] * len(maps) if evidence is None else list(evidence)
        for topo_map, lam in tqdm(list(zip(maps, rows)), desc="novelty calibration", unit="map", disable=not progress):
            value = self.evidence_log_likelihood(topo_map, evidence=lam)
            if math.isfinite(value):
                values.append(value)
        return NoveltyCalibration(np.array(values))

    # ------------------------------------------------------------------ the instance SPN
    def instance(self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = DEFAULT_SEED) -> InstanceSPN:
        """The instance SPN of ``topo_map``'s structure with K = ``partitions`` (default: the
        config's). Cached by structure when ``seed`` is not None (same seed, same partitions)."""
        return self._structure(topo_map, partitions, seed).instance

    def map_bp(self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = DEFAULT_SEED) -> MapBP:
        """Loopy BP over the factors of the same K partitions as :meth:`instance` (cached alike)."""
        return self._structure(topo_map, partitions, seed).map_bp(self)

    def _structure(self, topo_map: TopoMap, partitions: int | None, seed: int | None) -> _Structure:
        k = self.config.partitions if partitions is None else partitions
        attempts = max(self.config.attempts or k, k)
        arrays = topo_map.arrays()
        key = None
        if seed is not None:
            digest = hashlib.blake2b(arrays.edges.tobytes(), digest_size=16).hexdigest()
            key = (arrays.num_places, digest, k, attempts, seed)
            if key in self._cache:
                self._cache.move_to_end(key)
                cached = self._cache[key]
                return self._refresh(cached) if cached.due_for_refresh else cached  # what upkeep() would have done
        graph = place_graph(topo_map)
        templates = template_list(self.config.templates)
        previous = self._latest_structure(k, attempts, seed) if key is not None else None
        update, change = None, None
        if previous is not None:
            change = structure_change(previous.ids, previous.edges, arrays.ids, arrays.edges)
            if change.changed.sum() + (change.new_of_old < 0).sum() <= INCREMENTAL_SHARE * arrays.num_places:
                if previous.due_for_refresh:  # what upkeep() would have done between the maps
                    previous = self._refresh(previous)
                rng = np.random.default_rng([seed, int(key[1][:8], 16)])  # deterministic per sequence of maps
                update = update_partitions(previous.partitions, change.new_of_old, change.changed, graph, templates, rng)
            else:
                change = None
        if update is None:
            structure = self._fresh_structure(graph, arrays.edges, graph.components(), arrays.ids, (k, attempts, seed))
        else:
            parts = update.partitions
            regions = grown_components(previous.regions, arrays.num_places, change.added) if change.only_grew else graph.components()
            instance = InstanceSPN(parts, self.spns, self._weights, regions=regions, memos=self._memos, factors=self._factors)
            instance.inherit(previous.instance, update.kept, change.new_of_old)
            origin = (previous, update.kept, change.new_of_old)
            structure = _Structure(
                parts, arrays.edges, regions, instance, arrays.ids, (k, attempts, seed), previous.updates + 1, previous.baseline, origin
            )
        if key is not None:
            self._cache[key] = structure
            structure.key = key
            while len(self._cache) > 1 and (
                len(self._cache) > CACHE_SIZE or sum(s.partitions.num_places for s in self._cache.values()) > CACHE_PLACES
            ):
                self._cache.popitem(last=False)
        return structure

    def upkeep(self) -> bool:
        """Work that can wait until a map has been answered (the node does it between maps):
        once the latest structure's repairs pack worse than its last full partitioning by
        ``PACKING_DRIFT``, or after ``FULL_REPARTITION_EVERY`` repairs, its map is partitioned
        afresh and its last evidence answered again on the fresh structure (the instance
        SPN's answers and BP's messages, which the next revision starts from). The next
        revision is then repaired from a fresh packing without paying for one. Had this not
        run, the next query (of the next revision, or of this map again) does the same work
        first, so answers never depend on whether it ran (docs/design.md, "Growing maps").
        Not stoppable: when the next revision arrives meanwhile, finishing costs it less than
        doing it all again would. Returns whether there was such work."""
        if not self._cache:
            return False
        latest = next(reversed(self._cache.values()))
        if not latest.due_for_refresh:
            return False
        self._refresh(latest)
        return True

    def _refresh(self, structure: _Structure) -> _Structure:
        """``structure``'s map partitioned afresh (as a map seen the first time is), its last
        one-row evidence answered by the new instance SPN and (if it had one) BP, in the
        cache in ``structure``'s place."""
        graph = PlaceGraph.from_edges(structure.partitions.num_places, structure.edges)
        fresh = self._fresh_structure(graph, structure.edges, structure.regions, structure.ids, structure.settings)
        if (lam := structure.instance.last_evidence) is not None:
            fresh.instance.answer(lam[None], "posterior", warm=True)  # nothing to start from: answered afresh, remembered
        if structure._map_bp is not None and (bp_lam := structure._map_bp.last_evidence) is not None:
            fresh.map_bp(self).beliefs(bp_lam, warm=True)
        if structure.key is not None and self._cache.get(structure.key) is structure:
            self._cache[structure.key] = fresh
            fresh.key = structure.key
        return fresh

    def _fresh_structure(
        self, graph: PlaceGraph, edges: np.ndarray, regions: np.ndarray, ids: np.ndarray, settings: tuple[int, int, int]
    ) -> _Structure:
        """The structure of a map seen the first time: Algorithm 1's K partitions from the
        seed (the same for a given map) and their instance SPN; the baseline of later repairs."""
        k, attempts, seed = settings
        parts = partition_graph(graph, template_list(self.config.templates), k, np.random.default_rng(seed), attempts)
        instance = InstanceSPN(parts, self.spns, self._weights, regions=regions, memos=self._memos, factors=self._factors)
        return _Structure(parts, edges, regions, instance, ids, settings, 0, _density(parts))

    def _latest_structure(self, k: int, attempts: int, seed: int) -> _Structure | None:
        """The most recently used cached structure partitioned with the same K, attempts and
        seed: the previous revision of a map the node keeps receiving."""
        for structure in reversed(self._cache.values()):
            if structure.settings == (k, attempts, seed):
                return structure
        return None

    def clear_cache(self) -> None:
        """Forget the cached instance SPNs (e.g. after a run of one-off maps)."""
        self._cache.clear()

    def evidence(self, topo_map: TopoMap) -> np.ndarray:
        """[N, C] the map's evidence over the model's categories (:mod:`topo_spn.models.map_evidence`)."""
        return map_evidence(topo_map, self.categories)

    def evidence_log_likelihood(
        self,
        topo_map: TopoMap,
        partitions: int | None = None,
        seed: int | None = DEFAULT_SEED,
        evidence: np.ndarray | None = None,
    ) -> float:
        """The novelty score's raw measure of the map's own evidence, or of ``evidence``
        (per-place ``log S``, see ``TemplateInference.per_place_log_likelihood``), computed
        exactly as :meth:`infer` does, so that calibration and scoring compare like with like."""
        lam = self.evidence(topo_map) if evidence is None else _checked_evidence(evidence, len(topo_map), len(self.categories))
        if not informed_places(lam).any():
            return float("nan")
        return _novelty_measure(self.instance(topo_map, partitions, seed), lam, None)[0]

    # ------------------------------------------------------------------ inference
    @torch.inference_mode()  # no autograd bookkeeping: about 10 % of a small map's update (docs/design.md)
    def infer(
        self,
        topo_map: TopoMap,
        evidence: np.ndarray | None = None,
        partitions: int | None = None,
        seed: int | None = DEFAULT_SEED,
        mixing: Mixing | None = None,
        beliefs: Beliefs | None = None,
        should_stop: StopCheck | None = None,
    ) -> TemplateInference:
        """Marginals, MPE completion, log-likelihood and novelty of ``topo_map``.

        ``evidence`` [N, C] (model category order, ``topo_map.arrays()`` place order)
        replaces the map's own evidence: one-hot rows clamp, rows of ones are inferred,
        other rows are likelihoods. By default the map's categories clamp, soft evidence
        is used as likelihoods and placeholders / unlabelled places are inferred.
        ``seed`` fixes the partitions (None: fresh random partitions, not cached).
        ``beliefs``: "map" for map-wide loopy BP beliefs, "partitions" for the instance SPN's
        partitions mixed by ``mixing`` ("posterior": its exact marginals, "prior": the
        average of the partitions' own marginals, see :meth:`InstanceSPN.query`). None: the
        config's, except that giving ``mixing`` alone asks for "partitions".
        ``should_stop`` (optional) is asked between the steps (:mod:`topo_spn.models.superseded`):
        when it says so, :class:`~topo_spn.models.superseded.Superseded` ends the work.
        """
        category_permutation(tuple(topo_map.categories), self.categories)  # same category set?
        ids = topo_map.arrays().ids
        n, c = ids.shape[0], len(self.categories)
        lam = self.evidence(topo_map) if evidence is None else _checked_evidence(evidence, n, c)
        observed = observed_categories(lam)
        k = self.config.partitions if partitions is None else partitions
        if n == 0:
            return TemplateInference(
                ids, self.categories, np.zeros((0, c)), np.zeros(0, dtype=np.int64), 0.0, math.nan, math.nan,
                np.zeros(0), k,
            )
        structure = self._structure(topo_map, k, seed)
        stop_if_asked(should_stop)
        lam_t = torch.from_numpy(lam).to(torch.float32)[None]
        if beliefs is None:
            beliefs = "partitions" if mixing is not None else self.config.beliefs
        if beliefs == "partitions":
            query, mpe = structure.instance.answer(lam_t, mixing or self.config.mixing, warm=True)
            marginals = query.marginals
        else:  # log S and the leave-one-out ratios do not depend on the mixing; "posterior" is one backward pass
            # the ratios are read at observed places only: without any, no gradients
            query, mpe = structure.instance.answer(lam_t, "posterior", warm=True, gradients=bool((observed >= 0).any()))
            stop_if_asked(should_stop)
            marginals = structure.map_bp(self).beliefs(lam_t, warm=True, should_stop=should_stop).marginals
        log_likelihood = float(query.log_likelihood[0])
        per_place, soft = _novelty_measure(structure.instance, lam, log_likelihood)
        place_novelty = np.where(observed >= 0, query.log_loo_ratio[0].double().numpy(), np.nan)
        return TemplateInference(
            place_ids=ids,
            categories=self.categories,
            marginals=marginals[0].double().numpy(),
            mpe=mpe.assignment[0].numpy(),
            log_likelihood=log_likelihood,
            per_place_log_likelihood=per_place,
            novelty=(self.soft_calibration if soft else self.calibration).score(per_place),
            place_novelty=place_novelty,
            partitions=k,
        )

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        """Write the model to one file, atomically (see :mod:`topo_spn.models.template.file`)."""
        from topo_spn.models.template.file import save_template_model

        save_template_model(path, self)

    @classmethod
    def load(cls, path: str | Path) -> TemplateModel:
        """Read a model file; raises :class:`~topo_spn.models.template.file.TemplateFileError`."""
        from topo_spn.models.template.file import load_template_model

        return load_template_model(path)


@dataclass
class _Structure:
    """What depends only on a map's structure (and K, seed): its partitions, the instance SPN
    and, built on first use, the loopy-BP factors over the same partitions."""

    partitions: PartitionSet
    edges: np.ndarray
    regions: np.ndarray  # [N] the map's connected component of each place
    instance: InstanceSPN
    ids: np.ndarray  # place ids, in the order of the partitions' place indices
    settings: tuple[int, int, int]  # K, attempts, seed
    updates: int  # incremental updates since the last full partitioning
    baseline: float  # occurrences per place and partition of the last full partitioning
    # the previous revision's structure, the occurrences kept from it and its place
    # renumbering: BP starts from its messages (dropped once used)
    origin: tuple[_Structure, tuple[np.ndarray, ...], np.ndarray] | None = None
    _map_bp: MapBP | None = None
    key: tuple | None = None  # its key in the model's cache, once there

    @cached_property
    def density(self) -> float:
        return _density(self.partitions)

    @property
    def due_for_refresh(self) -> bool:
        """Whether the next revision should be repaired from a fresh partitioning of this
        map rather than from these partitions (see :meth:`TemplateModel.upkeep`)."""
        return self.updates >= FULL_REPARTITION_EVERY or self.density > self.baseline * (1 + PACKING_DRIFT)

    def map_bp(self, model: TemplateModel) -> MapBP:
        if self._map_bp is None:
            if self.origin is not None and self.origin[0]._map_bp is not None:
                previous, kept, new_of_old = self.origin
                self._map_bp = MapBP.successor(previous._map_bp, self.partitions, self.edges, kept, new_of_old)
            else:
                self._map_bp = MapBP(self.partitions, self.edges, model._factors, model.config.bp)
            self.origin = None
        return self._map_bp


def _novelty_measure(instance: InstanceSPN, lam: np.ndarray, log_s: float | None) -> tuple[float, bool]:
    """The novelty's raw measure of ``lam`` and whether it is the soft-evidence kind (see
    ``TemplateInference.per_place_log_likelihood``): per-place ``log S`` of the informed
    places; where some rows are soft and others observed, of the observed categories alone
    (soft rows marginalised); where every informed row is soft, of the soft rows (ranked
    among maps with a classifier's evidence). ``log_s``: ``log S(lam)`` when already known."""
    informed, observed = informed_places(lam), observed_categories(lam) >= 0
    soft = informed & ~observed
    count = int(informed.sum())
    if soft.any() and observed.any():
        lam = np.where(soft[:, None], 1.0, lam)
        log_s, count = None, int(observed.sum())
    if count == 0:
        return math.nan, False
    if log_s is None:
        log_s = float(instance.log_likelihood(torch.from_numpy(lam).to(torch.float32)[None])[0])
    return log_s / count, not observed.any()


def _density(partitions: PartitionSet) -> float:
    """Occurrences per place and partition: lower means more places in large templates."""
    return float(partitions.occurrences_per_partition().sum()) / max(1, partitions.num_places * partitions.num_partitions)


def _checked_evidence(evidence: np.ndarray, n: int, c: int) -> np.ndarray:
    lam = np.asarray(evidence, dtype=np.float64)
    if lam.shape != (n, c):
        raise TemplateModelError(f"evidence must be [{n}, {c}] (places x categories), got {lam.shape}")
    if not np.all(np.isfinite(lam)) or np.any(lam < 0) or (n and not np.all(lam.sum(axis=1) > 0)):
        raise TemplateModelError("evidence must be finite, non-negative and not all zero for any place")
    return lam
