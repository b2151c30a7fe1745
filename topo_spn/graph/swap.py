"""Two classes exchanged: the novelty test's "novel" labelling.

A map with the labels of two classes exchanged everywhere has the same graph and the same
classes, put where they do not belong (doorways where corridors were): what a model of
structure should find novel. The evaluation exchanges category indices, the reports and the
demo the categories of a map (:func:`swap_labels`); both go through :func:`swapped`, so the
three agree on what a swap is.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from topo_spn.graph.topo_map import TopoMap


def swapped(labels: np.ndarray, a: Any, b: Any) -> np.ndarray:
    """``labels`` (category indices or names) with every ``a`` made ``b`` and every ``b``
    made ``a``; other labels, unlabelled ones included, stay."""
    return np.where(labels == a, b, np.where(labels == b, a, labels))


def swap_labels(topo_map: TopoMap, a: str, b: str) -> TopoMap:
    """A copy of the map with categories ``a`` and ``b`` exchanged on every place."""
    result = topo_map.copy()
    places = list(result.places.values())
    names = np.array([p.category for p in places], dtype=object)
    for place, name in zip(places, swapped(names, a, b)):
        if name != place.category:
            result.set_category(place.id, name)
    return result
