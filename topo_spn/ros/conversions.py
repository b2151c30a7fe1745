"""Conversion between the map model (:mod:`topo_spn.graph`) and topo_spn_msgs messages.

Incoming messages come from other processes and may be malformed; ``msg_to_topo_map``
validates everything (through the same reader the bag code uses: it only needs attribute
access, so rclpy messages work too) and raises :class:`MessageError` with a specific reason, so a node
can log it and keep running.
"""

from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from topo_spn_msgs.msg import Edge, Place as PlaceMsg, PlaceBelief, SemanticMap, TopologicalMap

from topo_spn.data.msg_types import topo_map_from_msg
from topo_spn.graph.topo_map import TopoMap, TopoMapError
from topo_spn.models.loading import Beliefs


class MessageError(ValueError):
    """A received message cannot be turned into a consistent map."""


def topo_map_to_msg(topo_map: TopoMap, stamp: Time | None = None, frame_id: str = "map") -> TopologicalMap:
    msg = TopologicalMap()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.revision = int(topo_map.revision)
    msg.categories = list(topo_map.categories)
    msg.places = [
        PlaceMsg(
            id=int(p.id),
            position=Point(x=float(p.x), y=float(p.y), z=0.0),
            placeholder=bool(p.placeholder),
            category=p.category or "",
            evidence=[] if p.evidence is None else [float(v) for v in p.evidence],
        )
        for p in topo_map.places.values()
    ]
    msg.edges = [Edge(a=int(a), b=int(b), cost=float(cost)) for a, b, cost in topo_map.edges()]
    return msg


def msg_to_topo_map(msg: TopologicalMap) -> TopoMap:
    """Build a :class:`TopoMap` from a message, or raise :class:`MessageError` saying why not."""
    try:
        return topo_map_from_msg(msg)
    except TopoMapError as exc:
        raise MessageError(f"invalid TopologicalMap (revision {msg.revision}): {exc}") from exc


def semantic_map_msg(source: TopologicalMap, beliefs: Beliefs, method: str) -> SemanticMap:
    """The SemanticMap answering ``source`` (same header and revision)."""
    msg = SemanticMap(header=source.header, map_revision=source.revision, method=method)
    msg.categories = list(beliefs.categories)
    msg.log_likelihood = float(beliefs.log_likelihood)
    msg.novelty = float(beliefs.novelty)
    marginals = np.asarray(beliefs.marginals, dtype=np.float32)
    msg.places = [
        PlaceBelief(
            id=int(place_id),
            probabilities=array.array("f", marginals[i].tobytes()),
            most_likely=beliefs.mpe[i] or "",
            novelty=float(beliefs.place_novelty[i]),
        )
        for i, place_id in enumerate(beliefs.place_ids)
    ]
    return msg
