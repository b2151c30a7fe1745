"""Two classes exchanged: the novelty test's "novel" labelling.

A map with the labels of two classes exchanged everywhere has the same graph and the same
classes, put where they do not belong (doorways where corridors were): what a model of
structure should find novel. The evaluation exchanges category indices, the place-grid study
and the demo the categories of a map (:func:`swap_labels`); both go through :func:`swapped`,
so the three agree on what a swap is.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from topo_spn.graph.topo_map import Place, TopoMap


def swapped(labels: np.ndarray, a: Any, b: Any) -> np.ndarray:
    """``labels`` (category indices or names) with every ``a`` made ``b`` and every ``b``
    made ``a``; other labels, unlabelled ones included, stay."""
    return np.where(labels == a, b, np.where(labels == b, a, labels))


def swap_labels(topo_map: TopoMap, a: str, b: str) -> TopoMap:
    """A copy of the map with categories ``a`` and ``b`` exchanged on every place: in its
    observed category and in its evidence (a place classifier's likelihoods for ``a`` and
    ``b`` trade columns), so a map whose only evidence is soft is swapped too."""
    result = topo_map.copy()
    columns = np.arange(len(topo_map.categories))
    columns = swapped(columns, topo_map.category_index(a), topo_map.category_index(b))
    for place in list(result.places.values()):
        name = swapped(np.array([place.category], dtype=object), a, b)[0]
        evidence = None if place.evidence is None else place.evidence[columns]
        if name != place.category or evidence is not None:
            result.update_place(Place(place.id, place.x, place.y, place.placeholder, name, evidence))
    return result
