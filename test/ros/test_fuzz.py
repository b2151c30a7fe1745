"""Hostile inputs to real nodes over DDS: random and adversarial maps, grids and poses.

Each node runs in its own process; every bad input is sent alone and must be refused (one
log line, counted on /diagnostics), the node must stay alive, and the next good input must
be answered. Seeded, a few seconds per node.
"""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticArray
from fixtures.example_map import example_map
from nav_msgs.msg import OccupancyGrid
from processes import process_group
from ros_client import Client, latest_stat, mapper_topics, pose_msg, publish_each_until_rejected
from topo_spn_msgs.msg import SemanticMap, TopologicalMap

from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel
from topo_spn.ros.conversions import topo_map_to_msg
from topo_spn.ros.qos import LATCHED
from topo_spn.spn.learning import FitConfig


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    torch.set_num_threads(1)
    maps = [load_category_set("thesis4").apply(f.topo_map) for f in generate_floors(3, seed=3)]
    config = TemplateConfig(train_partitions=3, partitions=8, fit=FitConfig(method="soft_em", epochs=5, progress=False))
    path = tmp_path_factory.mktemp("model") / "model.tspn"
    TemplateModel.train(maps, config, category_set="thesis4", progress=False).save(path)
    return path


def _star(n: int) -> TopologicalMap:
    """One hub joined to every other place: what asked for 4.3 GB at 2,000 places."""
    topo_map = TopoMap(example_map().categories)
    for i in range(n):
        topo_map.places[i] = Place(i, math.cos(i), math.sin(i))
        topo_map.adjacency[i] = {}
    for i in range(1, n):
        topo_map.adjacency[0][i] = topo_map.adjacency[i][0] = 1.0
    topo_map._changed()
    return topo_map_to_msg(topo_map)


def _complete(n: int) -> TopologicalMap:
    topo_map = TopoMap(example_map().categories)
    for i in range(n):
        topo_map.add_place(Place(i, float(i), 0.0, category="CR"))
    for i in range(n):
        for j in range(i + 1, n):
            topo_map.add_edge(i, j, 1.0)
    return topo_map_to_msg(topo_map)


def _corrupted(rng: np.random.Generator) -> TopologicalMap:
    """The example map with one random field broken."""
    msg = topo_map_to_msg(example_map())
    kind = rng.integers(6)
    if kind == 0:
        msg.place_x[int(rng.integers(len(msg.place_x)))] = float(rng.choice([math.nan, math.inf, -math.inf]))
    elif kind == 1:
        msg.edge_b[int(rng.integers(len(msg.edge_b)))] = int(rng.integers(1000, 2**32))
    elif kind == 2:
        msg.place_category[int(rng.integers(len(msg.place_category)))] = int(rng.choice([-5, 4, 2**31 - 1]))
    elif kind == 3:
        msg.place_evidence = array.array("f", rng.random(int(rng.integers(1, 20))).astype(np.float32).tolist())
    elif kind == 4:
        msg.place_ids[1] = msg.place_ids[0]
    else:
        msg.edge_cost[0] = float(rng.choice([-1.0, math.nan]))
    return msg


def test_spn_inference_survives_hostile_maps(ros_env, model_path):
    rng = np.random.default_rng(0)
    bad = [_star(20_000), _complete(40), topo_map_to_msg(TopoMap(example_map().categories))]
    bad += [_corrupted(rng) for _ in range(8)]
    with process_group(ros_env) as group:
        node = group.start_python(
            "-m", "topo_spn.ros.inference_node", "--ros-args", "-p", f"model_path:={model_path}", "-p", "partitions:=8",
            "-p", "diagnostics_period:=0.1", "-p", "publish_markers:=false",
        )
        client = Client()
        try:
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            diagnostics = client.collect(DiagnosticArray, "/diagnostics", 10)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            client.spin_until(lambda: publisher.get_subscription_count() > 0, 30, "the node's subscription")
            for count, msg in enumerate(bad, start=1):
                msg.revision = 100 + count
            publish_each_until_rejected(client, publisher, diagnostics, bad)
            good = topo_map_to_msg(example_map())
            good.revision = 999
            publisher.publish(good)
            client.spin_until(lambda: any(a.map_revision == 999 for a in answers), 30, "beliefs of the good map")
        finally:
            client.close()
        assert node.poll() is None
    err = node.communicate(timeout=10)[1]
    assert {a.map_revision for a in answers} == {999}
    for count in range(1, len(bad) + 1):
        assert err.count(f"rejected TopologicalMap revision {100 + count}:") == 1, err
    assert "place 0 has 19999 neighbours, over the limit of 32" in err


def _grid(resolution: float = 0.05, origin: tuple[float, float] = (-2.0, -2.0), quaternion=(0.0, 0.0, 0.0, 1.0), size: int = 80) -> OccupancyGrid:
    """An empty room of ``size`` cells a side with walls, at ``origin``."""
    cells = np.zeros((size, size), dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 100
    msg = OccupancyGrid()
    msg.info.width = msg.info.height = size
    msg.info.resolution = resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    o = msg.info.origin.orientation
    o.x, o.y, o.z, o.w = quaternion
    msg.data = array.array("b", cells.ravel().tobytes())
    return msg


def test_topo_mapper_survives_hostile_grids_and_poses(ros_env):
    wrong_size = _grid()
    wrong_size.info.width = 81
    bad_grids = [
        _grid(resolution=1e-45), _grid(resolution=1e-9), _grid(resolution=1e-4), _grid(resolution=math.nan),
        _grid(origin=(1e20, 0.0)), _grid(origin=(1e300, -1e308)), _grid(origin=(math.nan, 0.0)),
        _grid(quaternion=(0.0, 0.0, 0.0, 0.0)), _grid(quaternion=(math.nan, 0.0, 0.0, 1.0)),
        _grid(quaternion=(0.7071, 0.0, 0.0, 0.7071)), wrong_size,
    ]
    bad_poses = [
        pose_msg(math.nan, 0.0), pose_msg(1e300, 0.0), pose_msg(0.0, 0.0, (0.0, 0.0, 0.0, 0.0)),
        pose_msg(0.0, 0.0, (0.7071, 0.0, 0.0, 0.7071)), pose_msg(0.0, 0.0, (math.nan, 0.0, 0.0, 1.0)),
    ]
    with process_group(ros_env) as group:
        mapper = group.start_python("-m", "topo_spn.ros.mapper_node", "--ros-args", "-p", "diagnostics_period:=0.1")
        client = Client()
        try:
            maps, diagnostics, grids, poses = mapper_topics(client)
            client.spin_until(lambda: grids.get_subscription_count() > 0 and poses.get_subscription_count() > 0, 30, "subscriptions")
            publish_each_until_rejected(client, grids, diagnostics, bad_grids, "inputs_rejected")
            grids.publish(_grid())
            client.spin_until(lambda: latest_stat(diagnostics, "grids_received") > len(bad_grids), 20, "the good grid")
            publish_each_until_rejected(client, poses, diagnostics, bad_poses, "inputs_rejected")
            while not maps:  # a good pose in the good grid: the mapper maps again
                poses.publish(pose_msg(0.0, 0.0))
                client.spin_until(lambda: bool(maps) or latest_stat(diagnostics, "poses_received") > len(bad_poses) + 20, 5, "a map")
        finally:
            client.close()
        assert mapper.poll() is None
    err = mapper.communicate(timeout=10)[1]
    assert err.count("ignored an occupancy grid:") == len(bad_grids), err
    assert err.count("ignored a pose:") == len(bad_poses), err
    assert "m is outside [0.005, 1.0] m" in err and "not a unit quaternion" in err and "rolls or pitches" in err
    assert len(maps[-1].place_ids) > 0
