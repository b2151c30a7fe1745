"""A map as a robot builds it: revisions that grow by a few places at a time.

The inference node sees a map grow while the robot explores: every publication adds one to
three places next to the known ones (and their edges), which is the update the
incremental partitions (:mod:`topo_spn.graph.partition_update`) are for. Replaying a
finished map place by place in breadth-first order from one of its places reproduces
that sequence from any map, COLD or generated, without a mapper in the loop.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

import numpy as np

from topo_spn.graph.topo_map import Place, TopoMap


def exploration_order(topo_map: TopoMap, start: int) -> list[int]:
    """Place ids in breadth-first order from ``start``, component after component (the
    others started at their lowest id)."""
    order: list[int] = []
    seen: set[int] = set()
    for root in [start] + sorted(topo_map.places):
        if root in seen:
            continue
        seen.add(root)
        queue = deque([root])
        while queue:
            place = queue.popleft()
            order.append(place)
            for other in sorted(topo_map.neighbors(place)):
                if other not in seen:
                    seen.add(other)
                    queue.append(other)
    return order


def growing_revisions(
    topo_map: TopoMap, rng: np.random.Generator, first: int = 10, step: tuple[int, int] = (1, 3)
) -> Iterator[TopoMap]:
    """Revisions of ``topo_map`` with ``first`` places, then ``step[0]`` to ``step[1]`` more
    each, in :func:`exploration_order` from a random place, until the whole map; each is
    the subgraph induced by its places (revision numbers count up from 1)."""
    if not topo_map.places:
        return
    order = exploration_order(topo_map, int(rng.choice(sorted(topo_map.places))))
    grown = TopoMap(topo_map.categories)
    size, revision = min(first, len(order)), 0
    while True:
        for place_id in order[len(grown) : size]:
            p = topo_map.places[place_id]
            grown.add_place(Place(p.id, p.x, p.y, p.placeholder, p.category, None if p.evidence is None else p.evidence.copy()))
            for other in topo_map.neighbors(place_id):
                if other in grown:
                    grown.add_edge(place_id, other, topo_map.adjacency[place_id][other])
        revision += 1
        grown.revision = revision
        yield grown.copy()
        if size == len(order):
            return
        size = min(len(order), size + int(rng.integers(step[0], step[1] + 1)))
