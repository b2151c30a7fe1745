"""The launch file and the RViz config, checked without launch_ros or rviz2 (neither is
installable here): the launch file is read as Python source, never executed, and what it
names must exist, be installed by setup.py, and be declared by the nodes it starts; the
RViz config must name only topics the nodes use, relative so that a namespace applies."""

from __future__ import annotations

import ast
import contextlib
import runpy
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import pytest
import yaml
from processes import process_group
from rcl_interfaces.srv import ListParameters
from ros_client import Client

from topo_spn.ros import inference_node, mapper_node

REPO_ROOT = Path(__file__).resolve().parents[2]
LAUNCH = REPO_ROOT / "launch" / "topo_spn.launch.py"
RVIZ = REPO_ROOT / "config" / "topo_spn.rviz"


@dataclass(frozen=True)
class LaunchedNode:
    """One ``launch_ros.actions.Node(...)`` of the launch file, as written."""

    executable: str
    name: str
    parameters: frozenset[str]  # the keys of the dicts in its parameters=[...]


def _calls(tree: ast.AST, function: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == function]


def _keyword(call: ast.Call, name: str) -> ast.expr:
    return next(k.value for k in call.keywords if k.arg == name)


def _constant(node: ast.expr) -> str:
    assert isinstance(node, ast.Constant), f"line {node.lineno}: expected a literal, got {ast.unparse(node)}"
    return node.value


def _launched_nodes(tree: ast.AST) -> list[LaunchedNode]:
    nodes = []
    for call in _calls(tree, "Node"):
        parameters = _keyword(call, "parameters")
        dicts = [item for item in parameters.elts if isinstance(item, ast.Dict)]
        keys = frozenset(_constant(key) for d in dicts for key in d.keys)
        nodes.append(LaunchedNode(_constant(_keyword(call, "executable")), _constant(_keyword(call, "name")), keys))
    return nodes


def _launch_arguments(tree: ast.AST) -> dict[str, ast.expr]:
    """DeclareLaunchArgument name -> its default_value expression."""
    return {_constant(call.args[0]): _keyword(call, "default_value") for call in _calls(tree, "DeclareLaunchArgument")}


@pytest.fixture(scope="module")
def launch_tree() -> ast.Module:
    return ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))


@pytest.fixture(scope="module")
def setup_kwargs() -> dict:
    """What setup.py passes to setuptools.setup (run with setup() replaced, in the repo root
    where its globs are relative to)."""
    with contextlib.chdir(REPO_ROOT), mock.patch("setuptools.setup") as setup:
        runpy.run_path(str(REPO_ROOT / "setup.py"))
    return setup.call_args.kwargs


def _installed(setup_kwargs: dict, folder: str) -> set[str]:
    return {source for destination, sources in setup_kwargs["data_files"] if destination == folder for source in sources}


def test_the_launch_file_starts_both_console_scripts(launch_tree, setup_kwargs):
    scripts = {entry.split("=")[0].strip() for entry in setup_kwargs["entry_points"]["console_scripts"]}
    executables = [node.executable for node in _launched_nodes(launch_tree)]
    assert sorted(executables) == ["spn_inference", "topo_mapper"]
    assert set(executables) <= scripts


def test_the_launch_file_its_params_files_and_the_rviz_config_are_installed(launch_tree, setup_kwargs):
    named = {n.value for n in ast.walk(launch_tree) if isinstance(n, ast.Constant) and str(n.value).endswith(".yaml")}
    assert named == {"topo_mapper.yaml", "spn_inference.yaml"}
    installed_config = _installed(setup_kwargs, "share/topo_spn/config")
    for name in named | {RVIZ.name}:
        assert (REPO_ROOT / "config" / name).is_file()
        assert f"config/{name}" in installed_config, f"setup.py does not install config/{name}"
    assert _installed(setup_kwargs, "share/topo_spn/launch") == {"launch/topo_spn.launch.py"}


def test_the_launch_arguments_are_declared_with_their_defaults(launch_tree):
    arguments = _launch_arguments(launch_tree)
    literal = {name: _constant(default) for name, default in arguments.items() if isinstance(default, ast.Constant)}
    assert literal == {"namespace": "", "use_sim_time": "false", "autostart": "true", "model_path": ""}
    assert {"mapper_params_file", "inference_params_file"} <= set(arguments)
    used = {_constant(call.args[0]) for call in _calls(launch_tree, "LaunchConfiguration")}
    assert used == set(arguments), "a LaunchConfiguration without its DeclareLaunchArgument (or one never used)"


def _declared_parameters(client: Client, node: str) -> set[str]:
    """The parameter names ``node`` has declared, asked over DDS as ``ros2 param list`` does."""
    service = client.node.create_client(ListParameters, f"/{node}/list_parameters")
    assert service.wait_for_service(timeout_sec=30), f"/{node} did not come up"
    future = service.call_async(ListParameters.Request())
    client.spin_until(future.done, 20, f"the parameters of /{node}")
    return set(future.result().result.names)


def _params_file_keys(name: str, node: str) -> set[str]:
    return set(yaml.safe_load((REPO_ROOT / "config" / name).read_text())[f"/**/{node}"]["ros__parameters"])


def test_every_parameter_the_launch_file_sets_is_declared_by_its_node(ros_env, launch_tree):
    """Run the real nodes (``topo-spn run`` starts both) and compare with what they declare:
    a parameter the node does not declare is silently ignored by ROS, never an error."""
    nodes = _launched_nodes(launch_tree)
    with process_group(ros_env) as group:
        runner = group.start_python("-m", "topo_spn.cli", "run")
        client = Client()
        try:
            declared = {node.name: _declared_parameters(client, node.name) for node in nodes}
        finally:
            client.close()
        assert runner.poll() is None, runner.communicate(timeout=10)[1]
    for node in nodes:
        assert {"use_sim_time", "autostart"} <= node.parameters, node
        assert node.parameters <= declared[node.name], f"{node.name} does not declare {node.parameters - declared[node.name]}"
        params_file = f"{node.executable}.yaml"
        undeclared = _params_file_keys(params_file, node.name) - declared[node.name]
        assert not undeclared, f"config/{params_file} sets {undeclared}, which {node.name} does not declare"
    assert "model_path" in next(n for n in nodes if n.executable == "spn_inference").parameters


def _rviz_topics(config: dict) -> dict[str, str]:
    """Display name -> the topic it shows."""
    return {d["Name"]: d["Topic"]["Value"] for d in config["Visualization Manager"]["Displays"] if "Topic" in d}


def _default_topics() -> set[str]:
    specs = [*mapper_node._parameter_specs(), *inference_node._parameter_specs()]
    return {spec.default for spec in specs if spec.name.endswith("_topic") and spec.default}


def test_the_rviz_config_shows_the_nodes_topics_in_the_map_frame():
    config = yaml.safe_load(RVIZ.read_text())
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == "map"
    topics = set(_rviz_topics(config).values())
    assert topics == {"map", "topo_map/markers", "semantic_map/markers"}
    assert topics <= _default_topics(), f"RViz shows topics no node uses: {topics - _default_topics()}"
    assert not any(topic.startswith("/") for topic in topics), "absolute topics ignore the namespace"
