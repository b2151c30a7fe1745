"""topo_spn's Fast DDS discovery profile: when it is used, and that Fast DDS takes it."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from topo_spn.ros.discovery import (
    LOCALHOST_UDP_PROFILE,
    PROFILE,
    PROFILE_VARIABLE,
    RANGE_VARIABLE,
    TRANSPORTS_VARIABLE,
    UDP_PROFILE,
    use_discovery_profile,
    use_udp_transport,
)

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


USER_CHOICES = (
    {PROFILE_VARIABLE: "/etc/mine.xml"},
    {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"},
    {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
    {"TOPO_SPN_DDS_PROFILE": "off"},
)


def _leaves_alone(use: Callable[[dict[str, str], Path], Path | None], choices: Sequence[dict[str, str]], tmp_path: Path) -> None:
    """``use`` returns None and leaves the environment as the user set it for each of
    ``choices``, and for a profile in the working directory (written last, in ``tmp_path``)."""
    for choice in choices:
        environ = dict(choice)
        assert use(environ, tmp_path) is None
        assert environ == choice
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    environ = {}
    assert use(environ, tmp_path) is None and environ == {}


def test_the_profile_is_used_unless_the_user_chose_otherwise(tmp_path: Path) -> None:
    environ: dict[str, str] = {}
    assert use_discovery_profile(environ, tmp_path) == PROFILE
    assert environ == {PROFILE_VARIABLE: str(PROFILE)}
    _leaves_alone(use_discovery_profile, USER_CHOICES, tmp_path)
    assert use_discovery_profile({"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}, Path("/")) == PROFILE


def test_udp_is_used_unless_the_user_chose_the_transports(tmp_path: Path) -> None:
    for environ in ({}, {PROFILE_VARIABLE: str(PROFILE)}, {RANGE_VARIABLE: "SUBNET"}):  # nothing chosen, or topo_spn's own profile
        before = dict(environ)
        assert use_udp_transport(environ, tmp_path) == UDP_PROFILE
        assert environ == {**before, PROFILE_VARIABLE: str(UDP_PROFILE)}
    environ = {RANGE_VARIABLE: "LOCALHOST", PROFILE_VARIABLE: str(PROFILE)}  # rmw would add shared memory: Fast DDS's own discovery
    assert use_udp_transport(environ, tmp_path) == LOCALHOST_UDP_PROFILE
    assert environ == {RANGE_VARIABLE: "SYSTEM_DEFAULT", PROFILE_VARIABLE: str(LOCALHOST_UDP_PROFILE)}
    assert use_discovery_profile(environ, tmp_path) is None and environ[PROFILE_VARIABLE] == str(LOCALHOST_UDP_PROFILE)
    transport_choices = (
        {RANGE_VARIABLE: "LOCALHOST", "ROS_STATIC_PEERS": "10.0.0.2"},
        {RANGE_VARIABLE: "OFF"},
        {"ROS_LOCALHOST_ONLY": "1"},
        {TRANSPORTS_VARIABLE: "SHM"},
    )
    _leaves_alone(use_udp_transport, (*transport_choices, *USER_CHOICES), tmp_path)


@pytest.mark.parametrize("profile", [UDP_PROFILE, LOCALHOST_UDP_PROFILE], ids=["default discovery", "localhost"])
def test_the_udp_profiles_use_udp_alone_with_large_buffers(profile: Path) -> None:
    """UDPv4 as the only transport, 4 MB socket buffers and the quick announcements; the
    localhost one also does what rmw_fastrtps sets for LOCALHOST discovery (no multicast,
    127.0.0.1 as the peer, 32 participants' ports)."""
    root = ET.parse(profile).getroot()
    (transport,) = root.findall("f:transport_descriptors/f:transport_descriptor", NS)
    assert transport.find("f:type", NS).text == "UDPv4"
    assert [transport.find(f"f:{name}", NS).text for name in ("sendBufferSize", "receiveBufferSize")] == ["4194304"] * 2
    rtps = root.find("f:participant", NS).find("f:rtps", NS)
    assert [t.text for t in rtps.findall("f:userTransports/f:transport_id", NS)] == [transport.find("f:transport_id", NS).text]
    assert rtps.find("f:useBuiltinTransports", NS).text == "false"
    period = rtps.find("f:builtin/f:discovery_config/f:leaseAnnouncement", NS)
    assert (int(period.find("f:sec", NS).text), int(period.find("f:nanosec", NS).text)) == (0, 250_000_000)
    peer = rtps.find("f:builtin/f:initialPeersList/f:locator/f:udpv4/f:address", NS)
    unicast = rtps.find("f:builtin/f:metatrafficUnicastLocatorList/f:locator/f:udpv4", NS)
    peers_range = transport.find("f:maxInitialPeersRange", NS)
    if profile == LOCALHOST_UDP_PROFILE:
        assert (peer.text, unicast is not None, peers_range.text) == ("127.0.0.1", True, "32")
    else:
        assert (peer, unicast, peers_range) == (None, None, None)


def test_the_profile_sets_the_announcement_period_and_nothing_else() -> None:
    participant = ET.parse(PROFILE).getroot().find("f:participant", NS)
    assert participant is not None and participant.get("is_default_profile") == "true"
    config = participant.find("f:rtps/f:builtin/f:discovery_config", NS)
    assert [child.tag.split("}")[1] for child in config] == ["leaseAnnouncement"]
    period = config.find("f:leaseAnnouncement", NS)
    assert (int(period.find("f:sec", NS).text), int(period.find("f:nanosec", NS).text)) == (0, 250_000_000)


def test_fast_dds_loads_the_profiles_without_complaint(tmp_path: Path) -> None:
    """A participant created with each profile: Fast DDS reports a profile it cannot parse
    (on stdout, as a truncated copy shows) and takes these silently."""
    script = "import rclpy; rclpy.init(); node = rclpy.create_node('profile_check'); node.destroy_node(); rclpy.shutdown()"
    for profile, discovery in ((PROFILE, "LOCALHOST"), (UDP_PROFILE, "SUBNET"), (LOCALHOST_UDP_PROFILE, "SYSTEM_DEFAULT")):
        good = subprocess.run([sys.executable, "-c", script], env={**_env(profile), RANGE_VARIABLE: discovery}, capture_output=True, text=True, timeout=60)
        assert good.returncode == 0 and "XMLPARSER" not in good.stdout + good.stderr, good.stdout + good.stderr
    broken = tmp_path / "broken.xml"
    broken.write_text(PROFILE.read_text()[:200])
    bad = subprocess.run([sys.executable, "-c", script], env=_env(broken), capture_output=True, text=True, timeout=60)
    assert "XMLPARSER" in bad.stdout + bad.stderr and "Error parsing" in bad.stdout + bad.stderr


def _env(profile: Path) -> dict[str, str]:
    return {**os.environ, PROFILE_VARIABLE: str(profile), "ROS_DOMAIN_ID": "93", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
