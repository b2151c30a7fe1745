"""The spn_inference node in its own process: beliefs for published maps, coalescing of
bursts, rejection of bad maps, and a missing model reported without dying."""

from __future__ import annotations

import array
import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticArray
from fixtures.example_map import example_map
from processes import process_group, run_python
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_client import Client, latest_stat, publish_each_until_rejected
from std_msgs.msg import Float64
from topo_spn_msgs.msg import SemanticMap, TopologicalMap

from topo_spn.data.growing import growing_revisions
from topo_spn.data.msg_types import semantic_map_from_msg
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import Place, TopoMap, disjoint_union
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel
from topo_spn.ros.conversions import msg_to_topo_map, topo_map_to_msg
from topo_spn.ros.qos import LATCHED
from topo_spn.spn.learning import FitConfig

CONFIG = "config/spn_inference.yaml"


@pytest.fixture(scope="module")
def maps():
    category_set = load_category_set("thesis4")
    return [category_set.apply(f.topo_map) for f in generate_floors(9, seed=3)]


@pytest.fixture(scope="module")
def model_path(maps, tmp_path_factory):
    torch.set_num_threads(1)
    config = TemplateConfig(train_partitions=5, fit=FitConfig(method="soft_em", epochs=10, progress=False))
    path = tmp_path_factory.mktemp("model") / "model.tspn"
    TemplateModel.train(maps[:4], config, category_set="thesis4", progress=False).save(path)
    return path


def _start_node(group, *params: str):
    args = ["-m", "topo_spn.ros.inference_node", "--ros-args", "--params-file", CONFIG]
    for param in params:
        args += ["-p", param]
    return group.start_python(*args)


@contextlib.contextmanager
def _answering_node(ros_env, model_path) -> Iterator[tuple[Client, list, list, Any]]:
    """The node (no markers) in its own process and a client collecting its SemanticMaps and
    /diagnostics, with a latched TopologicalMap publisher."""
    with process_group(ros_env) as group:
        _start_node(group, f"model_path:={model_path}", "publish_markers:=false")
        client = Client()
        try:
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            diagnostics = client.collect(DiagnosticArray, "/diagnostics", 10)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            yield client, answers, diagnostics, publisher
        finally:
            client.close()


def _publish_until_answered(client, publisher, msg, answers, timeout=30.0):
    client.spin_until(lambda: publisher.get_subscription_count() > 0, timeout, "the node's subscription")
    publisher.publish(msg)
    client.spin_until(lambda: any(a.map_revision == msg.revision for a in answers), timeout, f"beliefs of revision {msg.revision}")
    return next(a for a in answers if a.map_revision == msg.revision)


def _until_novelty(client, publisher, msg, novelty, timeout=20.0):
    """The novelty topic is a volatile stream: a score published before DDS matched the
    subscription is gone, so the same map is republished (a new revision) until one arrives."""
    deadline = time.monotonic() + timeout
    while not novelty:
        try:
            client.spin_until(lambda: len(novelty) > 0, 2.0, "the novelty topic")
        except AssertionError:
            if time.monotonic() > deadline:
                raise
            msg.revision += 1
            publisher.publish(msg)


def test_beliefs_of_a_published_map(ros_env, model_path):
    with process_group(ros_env) as group:
        node = _start_node(group, f"model_path:={model_path}")
        client = Client()
        try:
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            novelty = client.collect(Float64, "/novelty", 10)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            topo_map = example_map()
            msg = topo_map_to_msg(topo_map, client.node.get_clock().now().to_msg())
            answer = _publish_until_answered(client, publisher, msg, answers)
            _until_novelty(client, publisher, msg, novelty)
            late = client.collect(SemanticMap, "/semantic_map", LATCHED)
            client.spin_until(lambda: len(late) > 0, 10, "the latched SemanticMap")
        finally:
            client.close()
        assert node.poll() is None
    assert late[-1].map_revision == msg.revision
    assert answer.header.frame_id == "map" and answer.method == "template"
    assert list(answer.categories) == ["DW", "CR", "1PO", "2PO"]
    beliefs = semantic_map_from_msg(answer)
    assert beliefs.place_ids.tolist() == list(topo_map.places)
    probabilities = beliefs.probabilities
    np.testing.assert_allclose(probabilities.sum(axis=1), 1.0, atol=1e-5)
    for i, place in enumerate(topo_map.places.values()):
        if place.category is not None and not place.placeholder:
            assert beliefs.most_likely[i] == place.category, "observed categories clamp"
            assert probabilities[i, answer.categories.index(place.category)] == pytest.approx(1.0)
            assert math.isfinite(beliefs.place_novelty[i])
        else:
            assert beliefs.most_likely[i] in answer.categories
            assert math.isnan(beliefs.place_novelty[i])
    assert math.isfinite(answer.log_likelihood) and answer.log_likelihood < 0
    assert 0.0 <= answer.novelty <= 1.0 and novelty[-1].data == pytest.approx(answer.novelty)


def test_a_burst_is_coalesced_to_the_newest_map(ros_env, model_path, maps):
    big = disjoint_union(maps[4:9])
    with _answering_node(ros_env, model_path) as (client, answers, diagnostics, publisher):
        first = topo_map_to_msg(big)
        first.revision = 1
        _publish_until_answered(client, publisher, first, answers)
        # 50 maps within 0.1 s, a robot's map growing by 1-3 places each time: every one
        # changes the structure (a republished map would be answered from its cache), and
        # they come faster than the node answers any update
        growing = list(growing_revisions(big, np.random.default_rng(0), first=len(big) - 120))[-50:]
        burst = []
        for revision, topo_map in enumerate(growing, start=2):
            msg = topo_map_to_msg(topo_map)
            msg.revision = revision
            burst.append(msg)
        start = time.monotonic()
        for msg in burst:
            publisher.publish(msg)
            client.executor.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, start + 0.002 * (msg.revision - 1) - time.monotonic()))
        client.spin_until(lambda: any(a.map_revision == 51 for a in answers), 60, "beliefs of the newest map")
        client.spin_until(lambda: latest_stat(diagnostics, "maps_coalesced") > 0, 10, "diagnostics")
        time.sleep(1.0)
        client.executor.spin_once(timeout_sec=0.1)
    answered = {a.map_revision for a in answers} - {1}
    assert 51 in answered
    assert len(answered) < 25, f"{len(answered)} of 50 maps processed: stale maps were queued"
    assert len(answers[-1].place_ids) == len(growing[-1]) == len(big)


def _bad_messages() -> dict[str, TopologicalMap]:
    bad_edge = topo_map_to_msg(example_map())
    bad_edge.edge_a.append(1)
    bad_edge.edge_b.append(404)
    bad_edge.edge_cost.append(1.0)
    nan = topo_map_to_msg(example_map())
    nan.place_y[2] = float("nan")
    empty = topo_map_to_msg(TopoMap(example_map().categories))
    evidence = topo_map_to_msg(example_map())
    evidence.place_evidence = array.array("f", [0.5, 0.5, 0.0])
    other_categories = TopoMap(("CR", "DW"))
    other_categories.add_place(Place(1, 0.0, 0.0, category="CR"))
    return {
        "unknown place 404": bad_edge,
        "non-finite position": nan,
        "no places": empty,
        "place_evidence 3 values for 7 places x 4": evidence,
        "the map's categories ['CR', 'DW'] are not the model's": topo_map_to_msg(other_categories),  # the model's message
    }


def test_bad_maps_are_rejected_and_the_node_keeps_working(ros_env, model_path):
    bad = _bad_messages()
    with process_group(ros_env) as group:
        node = _start_node(group, f"model_path:={model_path}")
        client = Client()
        try:
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            diagnostics = client.collect(DiagnosticArray, "/diagnostics", 10)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            client.spin_until(lambda: publisher.get_subscription_count() > 0, 30, "the node's subscription")
            for revision, msg in enumerate(bad.values(), start=10):
                msg.revision = revision
            publish_each_until_rejected(client, publisher, diagnostics, list(bad.values()))
            good = topo_map_to_msg(example_map())
            good.revision = 99
            _publish_until_answered(client, publisher, good, answers)
        finally:
            client.close()
        assert node.poll() is None
    err = node.communicate(timeout=10)[1]
    assert {a.map_revision for a in answers} == {99}
    for reason in bad:
        assert reason in err, f"no log line for {reason!r}:\n{err}"


def test_missing_model_is_reported_a_good_one_can_be_set_and_a_bad_one_is_refused_at_run_time(ros_env, model_path, tmp_path):
    missing = tmp_path / "nope.tspn"
    with process_group(ros_env) as group:
        node = _start_node(group, f"model_path:={missing}")
        client = Client()
        try:
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            diagnostics = client.collect(DiagnosticArray, "/diagnostics", 10)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            publisher.publish(topo_map_to_msg(example_map()))
            client.spin_until(lambda: len(diagnostics) > 0, 20, "diagnostics")
            status = diagnostics[-1].status[0]
            assert status.level == b"\x02" and "no such model file" in status.message
            assert not answers
            setter = client.node.create_client(SetParameters, "/spn_inference/set_parameters")
            assert setter.wait_for_service(timeout_sec=20)
            value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(model_path))
            future = setter.call_async(SetParameters.Request(parameters=[Parameter(name="model_path", value=value)]))
            client.spin_until(future.done, 20, "set_parameters")
            assert future.result().results[0].successful
            bad_value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="bayes")
            future = setter.call_async(SetParameters.Request(parameters=[Parameter(name="method", value=bad_value)]))
            client.spin_until(future.done, 20, "set_parameters")
            result = future.result().results[0]
            assert not result.successful and "method must be one of template, place_grid" in result.reason
            client.spin_until(lambda: len(answers) > 0, 30, "beliefs once the model is set")
            corrupt = tmp_path / "corrupt.tspn"
            data = bytearray(model_path.read_bytes())
            data[len(data) // 2] ^= 0xFF
            corrupt.write_bytes(bytes(data))
            for bad_path, reason in ((corrupt, "not a usable template model"), (tmp_path, "is a directory"), ("/dev/null", "not a regular file")):
                value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(bad_path))
                future = setter.call_async(SetParameters.Request(parameters=[Parameter(name="model_path", value=value)]))
                client.spin_until(future.done, 20, "set_parameters")
                result = future.result().results[0]
                assert not result.successful and reason in result.reason, result.reason
            again = topo_map_to_msg(example_map())
            again.revision = 77
            publisher.publish(again)  # still answered: the working model was kept
            client.spin_until(lambda: any(a.map_revision == 77 for a in answers), 30, "beliefs under the kept model")
        finally:
            client.close()
        assert node.poll() is None
    assert "no such model file" in node.communicate(timeout=10)[1]


def test_invalid_start_parameter_exits_with_the_reason(ros_env):
    result = run_python(ros_env, "-m", "topo_spn.ros.inference_node", "--ros-args", "-p", "partitions:=0")
    assert result.returncode != 0 and "partitions" in result.stderr


def test_topo_spn_run_starts_both_nodes_in_one_process(ros_env, model_path):
    with process_group(ros_env) as group:
        runner = group.start_python("-m", "topo_spn.cli", "run", "--model", str(model_path), "--ros-args", "-p", "spn_inference:partitions:=7")
        client = Client()
        try:
            client.spin_until(
                lambda: {"topo_mapper", "spn_inference"} <= set(client.node.get_node_names()), 30, "both nodes in the graph"
            )
            answers = client.collect(SemanticMap, "/semantic_map", LATCHED)
            publisher = client.node.create_publisher(TopologicalMap, "/topo_map", LATCHED)
            msg = topo_map_to_msg(example_map())
            msg.revision = 5
            _publish_until_answered(client, publisher, msg, answers)
        finally:
            client.close()
        assert runner.poll() is None


def test_a_slow_map_is_abandoned_for_the_newer_one(ros_env, model_path, maps):
    """A large map partitioned afresh takes seconds; a small map published just after it is
    answered without waiting for them: the large one is abandoned (counted on
    /diagnostics), and the node goes on answering."""
    slow = disjoint_union([maps[4 + i % 5] for i in range(200)])  # 24,000 places: 1.4 s of partitioning (7,000: 0.3 s, done too soon)
    with _answering_node(ros_env, model_path) as (client, answers, diagnostics, publisher):
        warm_up = topo_map_to_msg(maps[0])
        warm_up.revision = 1
        _publish_until_answered(client, publisher, warm_up, answers)
        big, small = topo_map_to_msg(slow), topo_map_to_msg(maps[1])
        big.revision, small.revision = 2, 3
        publisher.publish(big)
        deadline = time.monotonic() + 0.5  # delivered, and the worker well into it
        while time.monotonic() < deadline:
            client.executor.spin_once(timeout_sec=0.05)
        publisher.publish(small)
        client.spin_until(lambda: any(a.map_revision == 3 for a in answers), 60, "beliefs of the newer map")
        client.spin_until(lambda: latest_stat(diagnostics, "maps_abandoned") >= 1, 10, "the abandoned map on /diagnostics")
    assert 2 not in {a.map_revision for a in answers}, "the superseded map was answered"
    assert len(next(a for a in answers if a.map_revision == 3).place_ids) == len(maps[1])


def test_a_growing_map_is_answered_as_in_process_with_upkeep_between_maps(ros_env, model_path, maps):
    """A robot's map growing by 1-3 places, each revision published once the previous one is
    answered: the node's beliefs are those of ``TemplateModel.infer`` over the same sequence
    in this process (where nothing calls ``upkeep``), and /diagnostics count the upkeeps
    the node did after publishing (drifted maps partitioned afresh for their next revision)."""
    floor = maps[5]
    revisions = list(growing_revisions(floor, np.random.default_rng(1), first=len(floor) // 2))
    msgs = []
    for revision, topo_map in enumerate(revisions, start=1):
        msg = topo_map_to_msg(topo_map)
        msg.revision = revision
        msgs.append(msg)
    with _answering_node(ros_env, model_path) as (client, answers, diagnostics, publisher):
        received = [_publish_until_answered(client, publisher, msg, answers) for msg in msgs]
        client.spin_until(lambda: latest_stat(diagnostics, "upkeeps") >= 1, 10, "upkeeps on /diagnostics")
    model = TemplateModel.load(model_path)
    for msg, answer in zip(msgs, received):
        expected = model.infer(msg_to_topo_map(msg), partitions=40, seed=0)
        beliefs = semantic_map_from_msg(answer)
        assert beliefs.place_ids.tolist() == expected.place_ids.tolist()
        np.testing.assert_allclose(beliefs.probabilities, expected.marginals, atol=1e-6)
        assert list(beliefs.most_likely) == expected.most_likely()
