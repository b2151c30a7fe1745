"""spn_inference as a managed node in its own process: lifecycle transitions (and refused
ones) from a client, and the ~/load_model and ~/infer services."""

from __future__ import annotations

import shutil
import time
from typing import Any

import numpy as np
from fixtures.example_map import example_map
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from processes import process_group
from rcl_interfaces.srv import GetParameters
from ros_client import Client
from test_inference_node import _bad_messages, _publish_until_answered, _start_node, maps, model_path  # noqa: F401 (fixtures)
from topo_spn_msgs.msg import SemanticMap, TopologicalMap
from topo_spn_msgs.srv import Infer, LoadModel

from topo_spn.ros.conversions import topo_map_to_msg
from topo_spn.ros.qos import LATCHED

QUIET_S = 1.0  # how long "nothing is published" is watched for


class NodeServices:
    """Calls to the node's services, one client per service."""

    def __init__(self, client: Client, node: str = "/spn_inference") -> None:
        self.client, self.node = client, node
        self.clients: dict[str, Any] = {}

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 20.0) -> Any:
        """The node's answer to ``request`` on service ``name`` (see :meth:`Client.answer`)."""
        if name not in self.clients:
            self.clients[name] = self.client.node.create_client(srv_type, f"{self.node}/{name}")
        return self.client.answer(self.clients[name], request, f"{self.node}/{name}", timeout)

    def transition(self, label: str = "", transition_id: int = 0) -> bool:
        return self.call(ChangeState, "change_state", ChangeState.Request(transition=Transition(id=transition_id, label=label))).success

    def state(self) -> str:
        return self.call(GetState, "get_state", GetState.Request()).current_state.label

    def parameter(self, name: str) -> Any:
        return self.call(GetParameters, "get_parameters", GetParameters.Request(names=[name])).values[0].string_value


def _map(revision: int) -> TopologicalMap:
    msg = topo_map_to_msg(example_map())
    msg.revision = revision
    return msg


def _quiet(client: Client, answers: list[SemanticMap], revision: int) -> bool:
    """True when no beliefs of ``revision`` arrive within QUIET_S seconds."""
    deadline = time.monotonic() + QUIET_S
    while time.monotonic() < deadline:
        client.executor.spin_once(timeout_sec=0.05)
    return not any(a.map_revision == revision for a in answers)


def test_transitions_from_a_lifecycle_manager(ros_env, model_path):
    with process_group(ros_env) as group:
        node = _start_node(group, f"model_path:={model_path}", "autostart:=false")
        client = Client()
        try:
            services = NodeServices(client)
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            publisher.publish(_map(1))
            assert services.state() == "unconfigured"
            assert _quiet(client, answers, 1) and publisher.get_subscription_count() == 0
            assert not services.transition(transition_id=99), "an unknown transition id is refused"
            assert not services.transition("activate"), "activate is not offered while unconfigured"
            assert services.state() == "unconfigured"

            assert services.transition("configure") and services.state() == "inactive"
            client.spin_until(lambda: publisher.get_subscription_count() > 0, 20, "the node's subscription")
            assert _quiet(client, answers, 1), "an inactive node holds the map"
            assert services.transition("activate") and services.state() == "active"
            client.spin_until(lambda: any(a.map_revision == 1 for a in answers), 30, "beliefs of the held map")

            assert services.transition("deactivate") and services.state() == "inactive"
            publisher.publish(_map(2))
            assert _quiet(client, answers, 2), "an inactive node publishes nothing"
            assert services.transition("cleanup") and services.state() == "unconfigured"

            assert services.transition("configure") and services.transition("activate")
            client.spin_until(lambda: any(a.map_revision == 2 for a in answers), 30, "beliefs after a new configuration")
        finally:
            client.close()
        assert node.poll() is None
    assert "Traceback" not in node.communicate(timeout=10)[1]


def test_load_model_and_infer_services(ros_env, model_path, tmp_path):
    other = tmp_path / "other.tspn"
    shutil.copy(model_path, other)
    with process_group(ros_env) as group:
        node = _start_node(group)  # no model_path: ~/load_model sets one
        client = Client()
        try:
            services = NodeServices(client)
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            refused = services.call(Infer, "infer", Infer.Request(map=_map(1)))
            assert not refused.success and "no model" in refused.message

            loaded = services.call(LoadModel, "load_model", LoadModel.Request(path=str(other)))
            assert loaded.success and str(other) in loaded.message
            assert services.parameter("model_path") == str(other) and services.parameter("method") == "template"
            _publish_until_answered(client, publisher, _map(1), answers)
            # the model's first answer for a structure differs from its cached ones by float32
            # rounding (~5e-6): compare two answers from its cache
            published = _publish_until_answered(client, publisher, _map(2), answers)

            answered = services.call(Infer, "infer", Infer.Request(map=_map(2)))
            assert answered.success, answered.message
            beliefs = answered.semantic_map
            assert beliefs.map_revision == 2 and list(beliefs.place_ids) == list(published.place_ids)
            np.testing.assert_allclose(beliefs.probabilities, published.probabilities, atol=1e-6)
            assert list(beliefs.most_likely) == list(published.most_likely)

            malformed = services.call(Infer, "infer", Infer.Request(map=_bad_messages()["unknown place 404"]))
            assert not malformed.success and "404" in malformed.message

            missing = services.call(LoadModel, "load_model", LoadModel.Request(path=str(tmp_path / "nope.tspn"), method="template"))
            assert not missing.success and "no such model file" in missing.message
            assert services.parameter("model_path") == str(other), "a refused file changes no parameter"
            _publish_until_answered(client, publisher, _map(3), answers)  # the working model was kept

            assert services.call(LoadModel, "load_model", LoadModel.Request(path=str(model_path))).success
            assert services.parameter("model_path") == str(model_path)
            _publish_until_answered(client, publisher, _map(4), answers)
        finally:
            client.close()
        assert node.poll() is None
    assert "Traceback" not in node.communicate(timeout=10)[1]
