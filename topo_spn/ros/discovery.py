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
from collections.abc import MutableMapping
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_discovery.xml")
PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
USER_PROFILE_VARIABLES = (PROFILE_VARIABLE, "FASTDDS_DEFAULT_PROFILES_FILE")
WORKING_DIRECTORY_PROFILE = "DEFAULT_FASTRTPS_PROFILES.xml"
SWITCH = "TOPO_SPN_DDS_PROFILE"
FAST_DDS = "rmw_fastrtps_cpp"


def use_discovery_profile(environ: MutableMapping[str, str] = os.environ, cwd: Path | None = None) -> Path | None:
    """Point Fast DDS at topo_spn's participant profile in ``environ`` (call before
    ``rclpy.init``); returns the profile, or None where it left the choice to the user."""
    if environ.get(SWITCH, "").lower() == "off" or environ.get("RMW_IMPLEMENTATION", FAST_DDS) != FAST_DDS:
        return None
    if any(environ.get(name) for name in USER_PROFILE_VARIABLES) or ((cwd or Path.cwd()) / WORKING_DIRECTORY_PROFILE).exists():
        return None
    environ[PROFILE_VARIABLE] = str(PROFILE)
    return PROFILE
