"""Conversion between the map model (:mod:`topo_spn.graph`) and topo_spn_msgs messages.

Incoming messages come from other processes and may be malformed; ``msg_to_topo_map``
validates everything (through the same reader the bag code uses: it only needs attribute
access, so rclpy messages work too) and raises :class:`MessageError` with a specific reason, so a node
can log it and keep running. The messages are arrays (one entry per place or edge), filled
here from numpy arrays through ``array.array`` buffers, never element by element.
"""

from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Time
from topo_spn_msgs.msg import SemanticMap, TopologicalMap

from topo_spn.data.msg_types import topo_map_fields, topo_map_from_msg
from topo_spn.graph.topo_map import TopoMap, TopoMapError
from topo_spn.models.loading import Beliefs
from topo_spn.ros.errors import RosError

# array.array type codes of the messages' numeric array element types
TYPECODES = {np.dtype(np.float64): "d", np.dtype(np.float32): "f", np.dtype(np.uint32): "I", np.dtype(np.int32): "i", np.dtype(np.uint8): "B"}


class MessageError(RosError, ValueError):
    """A received message cannot be turned into a consistent map."""


def as_field(values: np.ndarray) -> array.array:
    """A numpy array as the ``array.array`` an rclpy array field takes without a copy per element."""
    return array.array(TYPECODES[values.dtype], values.tobytes())


def topo_map_to_msg(topo_map: TopoMap, stamp: Time | None = None, frame_id: str = "map") -> TopologicalMap:
    msg = TopologicalMap()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    for name, value in topo_map_fields(topo_map).items():
        setattr(msg, name, as_field(value) if isinstance(value, np.ndarray) else value)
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
    index = {name: i for i, name in enumerate(beliefs.categories)}
    msg.place_ids = as_field(np.asarray(beliefs.place_ids).astype(np.uint32))
    msg.probabilities = as_field(np.asarray(beliefs.marginals, dtype=np.float32).ravel())
    msg.most_likely = as_field(np.array([index.get(name, -1) for name in beliefs.mpe], dtype=np.int32))
    msg.place_novelty = as_field(np.asarray(beliefs.place_novelty, dtype=np.float32))
    return msg
