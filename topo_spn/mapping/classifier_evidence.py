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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topo_spn.classifier.model import PlaceClassifier
from topo_spn.classifier.scan import RayEnd, cast_scans
from topo_spn.data.grid import OccupancyGrid
from topo_spn.graph.topo_map import Place, TopoMap

DEFAULT_MAX_UNKNOWN_SHARE = 0.1


class ClassifierEvidenceError(ValueError):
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
