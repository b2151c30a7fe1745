"""The rclpy QoS profiles of topo_spn (docs/design.md §6): built here and nowhere else.

Map-like topics are latched like map_server's /map (REP-2003): KeepLast(1), reliable,
transient-local, so a late subscriber gets the newest map at once. Streams (poses) use a
plain reliable depth-10 profile. The tools (replay, record, inspect) derive theirs from
what a bag or the live publishers offer, through the same :func:`qos_profile`, so that
"latched" means one thing everywhere.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Connection, QosDurability, QosReliability


def qos_profile(depth: int, reliable: bool = True, latched: bool = False) -> QoSProfile:
    """A keep-last profile: the only shape topo_spn needs, reduced to its two choices."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


LATCHED = qos_profile(depth=1, latched=True)

STREAM = qos_profile(depth=10)


def is_latched(profile: QoSProfile) -> bool:
    """Whether a late subscriber still gets the last messages (transient-local)."""
    return profile.durability == DurabilityPolicy.TRANSIENT_LOCAL


def qos_of_bag_connection(connection: Connection, fallback_depth: int = 10) -> QoSProfile:
    """The profile a bag's topic was offered with (its first offered profile), so a replay
    keeps latched topics latched; a plain stream when the bag does not say."""
    profiles = list(getattr(connection.ext, "offered_qos_profiles", []) or [])
    if not profiles or isinstance(profiles, str):
        return qos_profile(depth=fallback_depth)
    offered = profiles[0]
    return qos_profile(
        depth=max(1, int(offered.depth or fallback_depth)),
        reliable=offered.reliability != QosReliability.BEST_EFFORT,
        latched=offered.durability == QosDurability.TRANSIENT_LOCAL,
    )


def qos_matching_publishers(node: Node, topic: str, depth: int = 10) -> QoSProfile:
    """Reliable + transient-local only where every publisher offers it (as ros2 topic echo
    does), so latched topics are received and volatile ones are not refused as incompatible."""
    infos = node.get_publishers_info_by_topic(topic)
    return qos_profile(
        depth=depth,
        reliable=all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos),
        latched=bool(infos) and all(is_latched(i.qos_profile) for i in infos),
    )
