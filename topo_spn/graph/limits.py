"""Bounds on the maps a node accepts: what keeps one message from taking a node down.

Partitioning (Algorithm 1, :mod:`topo_spn.graph.partition`) works on all K partitions at
once, so its memory is K x (places + edges), which ``max_places`` and ``max_degree``
(at most places x max_degree / 2 edges) bound. It used to match
templates on a neighbour table of places x the largest degree, so one hub joined to every
place of a 2,000-place map (a 24 KB message) asked for 4.3 GB; the table is now capped
(hubs keep their complete neighbour lists beside it, :class:`~topo_spn.graph.templates.PlaceGraph`)
and such a star partitions in about 40 MB. ``max_degree`` stays as a check of plausibility:
a real building's topological map has a handful of neighbours per place (COLD: at most 8,
one per 45-degree view), so a place of hundreds is a broken or hostile message, refused up
front with the reason. The defaults are far above any building.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topo_spn.graph.sorted_keys import unique_keys, unique_keys_inverse

DEFAULT_MAX_PLACES = 100_000
DEFAULT_MAX_DEGREE = 32


@dataclass(frozen=True)
class MapLimits:
    """At most ``max_places`` places and ``max_degree`` distinct neighbours per place."""

    max_places: int = DEFAULT_MAX_PLACES
    max_degree: int = DEFAULT_MAX_DEGREE

    def problem(self, num_places: int, edge_a: np.ndarray, edge_b: np.ndarray) -> str | None:
        """Why a map of ``num_places`` places and edges ``edge_a[i]``-``edge_b[i]`` (place
        ids) is refused, or None."""
        if num_places > self.max_places:
            return f"{num_places} places exceed the limit of {self.max_places} (parameter max_places)"
        a, b = np.asarray(edge_a, dtype=np.int64), np.asarray(edge_b, dtype=np.int64)
        if a.size == 0:
            return None
        # ids made dense first, so that each undirected pair is one int64 key: unique rows
        # (np.unique(axis=0)) took 9 ms on a 10,000-place map's 11,000 edges, keys 1 ms
        ends, _, dense = unique_keys_inverse(np.concatenate([a, b]))
        low, high = np.minimum(dense[: a.size], dense[a.size :]), np.maximum(dense[: a.size], dense[a.size :])
        pairs = unique_keys(low * ends.size + high)
        degree = np.bincount(np.concatenate([pairs // ends.size, pairs % ends.size]), minlength=ends.size)
        if degree.max() > self.max_degree:
            hub = int(ends[np.argmax(degree)])
            return f"place {hub} has {int(degree.max())} neighbours, over the limit of {self.max_degree} (parameter max_degree)"
        return None
