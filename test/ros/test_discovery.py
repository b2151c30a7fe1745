"""topo_spn's Fast DDS discovery profile: when it is used, and that Fast DDS takes it."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from topo_spn.ros.discovery import PROFILE, PROFILE_VARIABLE, TRANSPORTS_VARIABLE, use_discovery_profile, use_udp_transport

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_is_used_unless_the_user_chose_otherwise(tmp_path: Path) -> None:
    environ: dict[str, str] = {}
    assert use_discovery_profile(environ, tmp_path) == PROFILE
    assert environ == {PROFILE_VARIABLE: str(PROFILE)}
    for choice in (
        {PROFILE_VARIABLE: "/etc/mine.xml"},
        {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"},
        {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
        {"TOPO_SPN_DDS_PROFILE": "off"},
    ):
        environ = dict(choice)
        assert use_discovery_profile(environ, tmp_path) is None
        assert environ == choice  # left as the user set it
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    environ = {}
    assert use_discovery_profile(environ, tmp_path) is None and environ == {}
    assert use_discovery_profile({"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}, Path("/")) == PROFILE


def test_udp_is_used_unless_the_user_chose_the_transports(tmp_path: Path) -> None:
    for environ in ({}, {PROFILE_VARIABLE: str(PROFILE)}):  # nothing chosen, or topo_spn's own profile
        assert use_udp_transport(environ, tmp_path) and environ[TRANSPORTS_VARIABLE] == "UDPv4"
    for choice in (
        {TRANSPORTS_VARIABLE: "SHM"},
        {PROFILE_VARIABLE: "/etc/mine.xml"},
        {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"},
        {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
        {"TOPO_SPN_DDS_PROFILE": "off"},
    ):
        environ = dict(choice)
        assert not use_udp_transport(environ, tmp_path)
        assert environ == choice
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    environ = {}
    assert not use_udp_transport(environ, tmp_path) and environ == {}


def test_the_profile_sets_the_announcement_period_and_nothing_else() -> None:
    participant = ET.parse(PROFILE).getroot().find("f:participant", NS)
    assert participant is not None and participant.get("is_default_profile") == "true"
    config = participant.find("f:rtps/f:builtin/f:discovery_config", NS)
    assert [child.tag.split("}")[1] for child in config] == ["leaseAnnouncement"]
    period = config.find("f:leaseAnnouncement", NS)
    assert (int(period.find("f:sec", NS).text), int(period.find("f:nanosec", NS).text)) == (0, 250_000_000)


def test_fast_dds_loads_the_profile_without_complaint(tmp_path: Path) -> None:
    """A participant created with the profile: Fast DDS reports a profile it cannot parse
    (on stdout, as a truncated copy shows) and takes this one silently."""
    script = "import rclpy; rclpy.init(); node = rclpy.create_node('profile_check'); node.destroy_node(); rclpy.shutdown()"
    good = subprocess.run([sys.executable, "-c", script], env=_env(PROFILE), capture_output=True, text=True, timeout=60)
    assert good.returncode == 0 and "XMLPARSER" not in good.stdout + good.stderr, good.stdout + good.stderr
    broken = tmp_path / "broken.xml"
    broken.write_text(PROFILE.read_text()[:200])
    bad = subprocess.run([sys.executable, "-c", script], env=_env(broken), capture_output=True, text=True, timeout=60)
    assert "XMLPARSER" in bad.stdout + bad.stderr and "Error parsing" in bad.stdout + bad.stderr


def _env(profile: Path) -> dict[str, str]:
    return {**os.environ, PROFILE_VARIABLE: str(profile), "ROS_DOMAIN_ID": "93", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
