"""A TopologicalMap crosses processes over Fast DDS intact, and the graph API sees its type.

Three separate processes: a publisher of the example map, a receiver (`topo-spn inspect
TOPIC`, which prints the message as YAML), and a lister (`topo-spn inspect`, what
`ros2 topic list -t` does).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml
from fixtures.example_map import example_map
from processes import process_group, run_python

TOPIC = "/roundtrip/topo_map"
PUBLISHER = str(Path(__file__).resolve().parents[1] / "fixtures" / "publish_example.py")


def _expected_fields() -> dict:
    topo_map = example_map()
    places = list(topo_map.places.values())
    index = {name: i for i, name in enumerate(topo_map.categories)}
    with_evidence = any(p.evidence is not None for p in places)
    edges = topo_map.edges()
    return {
        "revision": topo_map.revision,
        "categories": list(topo_map.categories),
        "place_ids": [p.id for p in places],
        "place_x": [p.x for p in places],
        "place_y": [p.y for p in places],
        "place_placeholder": [int(p.placeholder) for p in places],
        "place_category": [index.get(p.category, -1) for p in places],
        "place_has_evidence": [int(p.evidence is not None) for p in places] if with_evidence else [],
        "place_evidence": [
            float(v) for p in places for v in (p.evidence if p.evidence is not None else [1.0] * len(index))
        ] if with_evidence else [],
        "edge_a": [a for a, _, _ in edges],
        "edge_b": [b for _, b, _ in edges],
        "edge_cost": [cost for _, _, cost in edges],
    }


def _assert_same(received, expected, path: str = "msg") -> None:
    """Recursive equality, floats to float32 precision."""
    if isinstance(expected, dict):
        assert list(received) == list(expected), f"{path}: fields {list(received)} != {list(expected)}"
        for key in expected:
            _assert_same(received[key], expected[key], f"{path}.{key}")
    elif isinstance(expected, list):
        assert len(received) == len(expected), f"{path}: {len(received)} items != {len(expected)}"
        for i, (r, e) in enumerate(zip(received, expected)):
            _assert_same(r, e, f"{path}[{i}]")
    elif isinstance(expected, float):
        assert received == pytest.approx(expected, abs=1e-6), path
    else:
        assert received == expected and type(received) is type(expected), f"{path}: {received!r} != {expected!r}"


def test_topological_map_arrives_intact_in_another_process(ros_env):
    with process_group(ros_env) as group:
        publisher = group.start_python(PUBLISHER, "--topic", TOPIC)
        echo = run_python(ros_env, "-m", "topo_spn.cli", "inspect", TOPIC, "--count", "1", "--timeout", "20")
        assert publisher.poll() is None, "publisher died"
    assert echo.returncode == 0, echo.stderr
    documents = [d for d in yaml.safe_load_all(echo.stdout) if d is not None]
    assert len(documents) == 1
    msg = documents[0]
    assert msg["header"]["frame_id"] == "map"
    assert msg["header"]["stamp"]["sec"] > 1_600_000_000, "stamp is the publisher's clock"
    header = msg.pop("header")
    assert set(header) == {"stamp", "frame_id"}
    _assert_same(msg, _expected_fields())


def test_graph_api_lists_the_topic_with_its_type(ros_env):
    with process_group(ros_env) as group:
        group.start_python(PUBLISHER, "--topic", TOPIC)
        deadline = time.monotonic() + 30
        listing = ""
        while time.monotonic() < deadline:
            result = run_python(ros_env, "-m", "topo_spn.cli", "inspect", "--wait", "1.5")
            assert result.returncode == 0, result.stderr
            listing = result.stdout
            if TOPIC in listing:
                break
    assert f"{TOPIC} [topo_spn_msgs/msg/TopologicalMap]" in listing.splitlines(), listing
