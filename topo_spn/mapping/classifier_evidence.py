"""Category evidence for the mapper's places from a place classifier (no room annotations).

On a real robot nobody annotates rooms: what a place looks like in the occupancy grid is the
evidence (:mod:`topo_spn.classifier`). The mapper's map may hold fewer categories than the
classifier knows (thesis4 drops UN from the map while the classifier keeps it as a class
of its own): the likelihoods of the map's categories are the classifier's columns of the
same names, rescaled to a maximum of 1 (a likelihood is defined up to a constant).

Visited places always get evidence. A placeholder gets it only where the grid around it is
known well enough: at most ``max_unknown_share`` of its virtual scan's rays may end in
unknown space. A placeholder at the frontier sees mostly unknown space, and a scan cut
short by it would look like a small room.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.classifier.model import ClassifierConfig, PlaceClassifier
from topo_spn.classifier.samples import place_samples
from topo_spn.classifier.scan import RayEnd, cast_scans
from topo_spn.data.grid import OccupancyGrid
from topo_spn.data.sequence import Sequence as MapSequence
from topo_spn.graph.categories import CategorySet
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.mapping.errors import MappingError

DEFAULT_MAX_UNKNOWN_SHARE = 0.1


class ClassifierEvidenceError(MappingError, ValueError):
    """A classifier that cannot give evidence for the map's categories."""


@dataclass(frozen=True)
class ClassifierEvidence:
    """A classifier, the column of each map category in its output, and the placeholder rule."""

    classifier: PlaceClassifier
    columns: np.ndarray
    max_unknown_share: float = DEFAULT_MAX_UNKNOWN_SHARE

    @classmethod
    def for_categories(
        cls, classifier: PlaceClassifier, categories: Sequence[str], max_unknown_share: float = DEFAULT_MAX_UNKNOWN_SHARE
    ) -> ClassifierEvidence:
        missing = [c for c in categories if c not in classifier.categories]
        if missing:
            raise ClassifierEvidenceError(
                f"the classifier knows {list(classifier.categories)}, not the map's {missing}"
            )
        if not 0 <= max_unknown_share <= 1:
            raise ClassifierEvidenceError(f"max_unknown_share must be in [0, 1], got {max_unknown_share}")
        columns = np.array([classifier.categories.index(c) for c in categories], dtype=np.int64)
        return cls(classifier, columns, max_unknown_share)

    def evidence(self, grid: OccupancyGrid, positions: np.ndarray, placeholder: np.ndarray) -> np.ndarray:
        """[N, C] likelihoods over the map's categories for places at ``positions``; rows of
        NaN for placeholders whose surroundings are not known well enough."""
        scans = cast_scans(grid, np.asarray(positions, dtype=np.float64).reshape(-1, 2), self.classifier.config.scan)
        rows = self.classifier.likelihoods(scans)[:, self.columns]
        rows = rows / rows.max(axis=1, keepdims=True)
        unknown_share = (scans.ends == RayEnd.UNKNOWN).mean(axis=1) if scans.num_rays else np.zeros(len(rows))
        vague = np.asarray(placeholder, dtype=bool) & (unknown_share > self.max_unknown_share)
        rows[vague] = np.nan
        return rows

    def label(self, topo_map: TopoMap, grid: OccupancyGrid, place_ids: Sequence[int]) -> int:
        """Set the evidence of ``place_ids`` (the map's places) from the classifier; the
        number of places whose evidence changed."""
        places = [topo_map.places[i] for i in place_ids]
        if not places:
            return 0
        positions = np.array([(p.x, p.y) for p in places])
        rows = self.evidence(grid, positions, np.array([p.placeholder for p in places]))
        changed = 0
        for place, row in zip(places, rows):
            evidence = None if np.isnan(row).any() else row
            same = (evidence is None) == (place.evidence is None) and (evidence is None or np.allclose(evidence, place.evidence))
            if not same:
                topo_map.update_place(Place(place.id, place.x, place.y, place.placeholder, place.category, evidence))
                changed += 1
        return changed


def held_out_classifier_evidence(
    sequences: Sequence[MapSequence],
    maps: Sequence[TopoMap],
    category_set: CategorySet,
    config: ClassifierConfig | None = None,
    max_unknown_share: float = DEFAULT_MAX_UNKNOWN_SHARE,
) -> Callable[[Sequence[int], Sequence[int]], list[np.ndarray]]:
    """Soft evidence for held-out maps as a robot's map would carry it, for calibrating the
    novelty of classifier-fed maps (``TemplateModel.train(soft_evidence=...)``).

    ``maps[i]`` is the map of ``sequences[i]`` (places on its grid). Called with (training
    indices, held-out indices), it trains a classifier on the training sequences' labelled
    places and gives each held-out map its likelihoods, by the mapper's rule (rows of ones
    where a placeholder sees too much unknown space). Why one classifier per fold: on its
    own training floors a classifier is more accurate than on a new one, and the reference
    must read maps as new ones are read."""

    def evidence(rest: Sequence[int], held_out: Sequence[int]) -> list[np.ndarray]:
        samples = place_samples([sequences[i] for i in rest], category_set, (config or ClassifierConfig()).scan)
        classifier = PlaceClassifier.train(samples, config or ClassifierConfig(), category_set=category_set.name)
        rows = []
        for i in held_out:
            source = ClassifierEvidence.for_categories(classifier, maps[i].categories, max_unknown_share)
            arrays = maps[i].arrays()
            lam = source.evidence(sequences[i].grid, arrays.positions, arrays.placeholder)
            rows.append(np.where(np.isnan(lam).any(axis=1, keepdims=True), 1.0, lam))
        return rows

    return evidence
