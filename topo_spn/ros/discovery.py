"""Quick discovery of late joiners: topo_spn's default Fast DDS participant profile.

A participant that joins late learns of a running one only when that one announces itself
again, and Fast DDS announces every 3 s: measured here, a fresh subscriber received a
latched message 0.01–2.5 s after subscribing (3 of 10 tries over 0.3 s), however quickly it
had started. With the publisher announcing every 0.25 s it took at most 0.45 s (15 tries).
So every topo_spn process (the nodes, ``topo-spn run``, the bag tools) points Fast DDS at
``fastdds_discovery.xml`` before rclpy starts, which sets that period and nothing else,
unless the user has chosen a profile of their own, runs another RMW, or sets
``TOPO_SPN_DDS_PROFILE=off`` (docs/design.md, "ROS 2 interface").

This Fast DDS (2.14) reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` and, without it, a
``DEFAULT_FASTRTPS_PROFILES.xml`` in the working directory; it ignores
``FASTDDS_DEFAULT_PROFILES_FILE`` without a word, but a user who sets it meant a profile.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, MutableMapping
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_discovery.xml")
PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
USER_PROFILE_VARIABLES = (PROFILE_VARIABLE, "FASTDDS_DEFAULT_PROFILES_FILE")
WORKING_DIRECTORY_PROFILE = "DEFAULT_FASTRTPS_PROFILES.xml"
SWITCH = "TOPO_SPN_DDS_PROFILE"
FAST_DDS = "rmw_fastrtps_cpp"
TRANSPORTS_VARIABLE = "FASTDDS_BUILTIN_TRANSPORTS"
RANGE_VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
UDP_PROFILE = Path(__file__).with_name("fastdds_udp.xml")
LOCALHOST_UDP_PROFILE = Path(__file__).with_name("fastdds_localhost_udp.xml")


def use_discovery_profile(environ: MutableMapping[str, str] = os.environ, cwd: Path | None = None) -> Path | None:
    """Point Fast DDS at topo_spn's participant profile in ``environ`` (call before
    ``rclpy.init``); returns the profile, or None where it left the choice to the user."""
    if _left_to_the_user(environ, cwd):
        return None
    environ[PROFILE_VARIABLE] = str(PROFILE)
    return PROFILE


def _left_to_the_user(environ: Mapping[str, str], cwd: Path | None, ours: str | None = None) -> bool:
    """Whether the user took Fast DDS's configuration into their own hands: the switch is
    off, another RMW runs, or a profile is chosen (by either variable, other than ``ours``,
    or in the working directory)."""
    if environ.get(SWITCH, "").lower() == "off" or environ.get("RMW_IMPLEMENTATION", FAST_DDS) != FAST_DDS:
        return True
    if any(environ.get(name) and environ.get(name) != ours for name in USER_PROFILE_VARIABLES):
        return True
    return ((cwd or Path.cwd()) / WORKING_DIRECTORY_PROFILE).exists()


def use_udp_transport(environ: MutableMapping[str, str] = os.environ, cwd: Path | None = None) -> Path | None:
    """Point Fast DDS at a profile that uses UDPv4 alone, not shared memory beside it, in
    ``environ`` (call before ``rclpy.init``); returns the profile, or None where it left the
    choice to the user. For a node that is restarted after SIGKILL
    (:mod:`topo_spn.ros.respawn`): its successor reuses the killed participant's
    shared-memory port, and a latched message then reached it 2.3-3.6 s after it started,
    against 0.22-0.24 s over UDPv4 (six kills each). With 4 MB socket buffers a 9,580-place
    map arrives as fast as over shared memory (docs/design.md, "Restarts").

    Where discovery is kept on the host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``),
    rmw_fastrtps sets its own transports, shared memory included, over any profile's; there
    the same localhost discovery is asked of Fast DDS itself (``SYSTEM_DEFAULT`` and
    ``fastdds_localhost_udp.xml``). Left alone where the user chose transports
    (``FASTDDS_BUILTIN_TRANSPORTS``), a profile, static peers, the deprecated
    ``ROS_LOCALHOST_ONLY``, no discovery or another RMW, or set ``TOPO_SPN_DDS_PROFILE=off``."""
    if _left_to_the_user(environ, cwd, ours=str(PROFILE)) or environ.get(TRANSPORTS_VARIABLE) or environ.get("ROS_LOCALHOST_ONLY") == "1":
        return None
    discovery = environ.get(RANGE_VARIABLE, "").upper()
    if discovery == "OFF" or (discovery == "LOCALHOST" and environ.get("ROS_STATIC_PEERS")):  # rmw adds peers to LOCALHOST only
        return None
    profile = UDP_PROFILE
    if discovery == "LOCALHOST":
        environ[RANGE_VARIABLE] = "SYSTEM_DEFAULT"
        profile = LOCALHOST_UDP_PROFILE
    environ[PROFILE_VARIABLE] = str(profile)
    return profile
