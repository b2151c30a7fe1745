"""topo_mapper as a managed node in its own process: lifecycle transitions over
/topo_mapper/change_state, and the save_map / load_map / reset services."""

from __future__ import annotations

import shutil
import time

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import OccupancyGrid
from processes import process_group
from ros_client import Client
from rosbags.rosbag2 import Reader
from std_srvs.srv import Trigger
from topo_spn_msgs.msg import TopologicalMap
from topo_spn_msgs.srv import LoadMap, SaveMap

from topo_spn.data.bags import read_sequence_bag
from topo_spn.graph.topo_map import maps_close
from topo_spn.ros.conversions import msg_to_topo_map
from topo_spn.ros.qos import LATCHED, STREAM

RES = 0.05
SERVICES = {
    "change_state": ChangeState, "get_state": GetState, "save_map": SaveMap, "load_map": LoadMap, "reset": Trigger,
}


def _corridor() -> OccupancyGrid:
    """A free 12 m x 4 m corridor walled all round, origin (0, 0)."""
    width, height = int(12 / RES), int(4 / RES)
    cells = np.zeros((height, width), dtype=np.int8)
    cells[:2, :] = cells[-2:, :] = cells[:, :2] = cells[:, -2:] = 100
    msg = OccupancyGrid()
    msg.info.width, msg.info.height, msg.info.resolution = width, height, RES
    msg.info.origin.orientation.w = 1.0
    msg.data = cells.reshape(-1).tolist()
    return msg


class Mapper:
    """The test's side of one topo_mapper process: its services, inputs and maps."""

    def __init__(self, client: Client) -> None:
        node = client.node
        self.client = client
        self.services = {name: node.create_client(kind, f"/topo_mapper/{name}") for name, kind in SERVICES.items()}
        self.maps = client.collect(TopologicalMap, "/topo_map", LATCHED)
        self.grid_pub = node.create_publisher(OccupancyGrid, "/map", LATCHED)
        self.pose_pub = node.create_publisher(PoseWithCovarianceStamped, "/amcl_pose", STREAM)
        for name, service in self.services.items():
            assert service.wait_for_service(timeout_sec=20), f"no /topo_mapper/{name} service"

    def call(self, name: str, **fields):
        return self.client.answer(self.services[name], SERVICES[name].Request(**fields), f"/topo_mapper/{name}")

    def transition(self, transition_id: int) -> bool:
        return self.call("change_state", transition=Transition(id=transition_id)).success

    def state(self) -> str:
        return self.call("get_state").current_state.label

    def walk(self, xs: np.ndarray) -> None:
        """Publish poses along the corridor's centre line, one per 0.1 s of spinning."""
        pose = PoseWithCovarianceStamped()
        pose.pose.pose.orientation.w = 1.0
        for x in xs:
            pose.pose.pose.position.x, pose.pose.pose.position.y = float(x), 2.0
            self.pose_pub.publish(pose)
            self.spin(0.1)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.client.executor.spin_once(timeout_sec=0.02)

    def settle(self, quiet_s: float = 1.5, timeout: float = 30.0) -> None:
        """Spin until no new map arrived for ``quiet_s``."""
        deadline, count, last_change = time.monotonic() + timeout, len(self.maps), time.monotonic()
        while time.monotonic() - last_change < quiet_s and time.monotonic() < deadline:
            self.client.executor.spin_once(timeout_sec=0.05)
            if len(self.maps) != count:
                count, last_change = len(self.maps), time.monotonic()


def _files(bag) -> dict:
    return {f.name: f.read_bytes() for f in bag.iterdir()}


def _drive_an_unconfigured_mapper(ros_env, tmp_path) -> tuple:
    """One mapper started unconfigured, driven through its lifecycle and services; returns
    the bag it saved and the map it had published then."""
    bag = tmp_path / "corridor_map"
    with process_group(ros_env) as group:
        process = group.start_python("-m", "topo_spn.ros.mapper_node", "--ros-args", "-p", "autostart:=false")
        client = Client()
        try:
            mapper = Mapper(client)
            assert mapper.state() == "unconfigured"
            mapper.grid_pub.publish(_corridor())
            mapper.walk(np.linspace(1.0, 2.0, 6))
            assert not mapper.maps, "an unconfigured mapper publishes no map"

            assert not mapper.transition(99), "an invalid transition is refused"
            assert mapper.state() == "unconfigured", "and the node lives on"
            assert mapper.transition(Transition.TRANSITION_CONFIGURE) and mapper.transition(Transition.TRANSITION_ACTIVATE)
            assert mapper.state() == "active"
            mapper.walk(np.linspace(1.0, 6.0, 26))
            client.spin_until(lambda: len(mapper.maps) > 0, 20, "a map once active")
            mapper.settle()
            published = mapper.maps[-1]

            answer = mapper.call("save_map", path=str(bag))
            assert answer.success, answer.message
            written = _files(bag)
            answer = mapper.call("save_map", path=str(bag))
            assert not answer.success and "exists already" in answer.message
            assert _files(bag) == written, "the existing bag is untouched"

            assert mapper.transition(Transition.TRANSITION_DEACTIVATE)
            count = len(mapper.maps)
            mapper.walk(np.linspace(6.0, 10.0, 15))
            assert len(mapper.maps) == count, "an inactive mapper publishes no map"

            corrupt = tmp_path / "corrupt"
            shutil.copytree(bag, corrupt)
            (data_file,) = corrupt.glob("*.mcap")
            data_file.write_bytes(data_file.read_bytes()[:300])
            answer = mapper.call("load_map", path=str(corrupt))
            assert not answer.success and "truncated" in answer.message, answer.message
            kept = tmp_path / "after_corrupt"
            assert mapper.call("save_map", path=str(kept)).success
            assert maps_close(read_sequence_bag(kept).topo_map, msg_to_topo_map(published)), "the map is kept"

            assert mapper.call("reset").success
            assert mapper.transition(Transition.TRANSITION_ACTIVATE)
            client.spin_until(lambda: len(mapper.maps) > count, 20, "the reset map on activation")
            assert len(mapper.maps[-1].place_ids) == 0 and mapper.maps[-1].revision > published.revision
        finally:
            client.close()
        assert process.poll() is None, "mapper died"
    return bag, msg_to_topo_map(published)


def test_managed_mapper_transitions_saves_and_a_fresh_mapper_resumes(ros_env, tmp_path):
    bag, published = _drive_an_unconfigured_mapper(ros_env, tmp_path)
    with Reader(bag) as reader:
        assert {c.topic for c in reader.connections} >= {"/map", "/amcl_pose", "/topo_map"}
    assert maps_close(read_sequence_bag(bag).topo_map, published)
    with process_group(ros_env) as group:
        process = group.start_python("-m", "topo_spn.ros.mapper_node")
        client = Client()
        try:
            mapper = Mapper(client)
            assert mapper.state() == "active", "autostart"
            answer = mapper.call("load_map", path=str(bag))
            assert answer.success, answer.message
            client.spin_until(lambda: len(mapper.maps) > 0, 20, "the loaded map")
            loaded = msg_to_topo_map(mapper.maps[-1])
            assert maps_close(loaded, published) and loaded.revision == published.revision
            mapper.walk(np.linspace(6.0, 11.0, 21))  # mapped on the loaded grid: none was sent
            mapper.settle()
            final = msg_to_topo_map(mapper.maps[-1])
        finally:
            client.close()
        assert process.poll() is None, "mapper died"
    new_ids = set(final.places) - set(published.places)
    assert new_ids and min(new_ids) > max(published.places), "place ids continue after the loaded ones"
    assert final.revision > published.revision
