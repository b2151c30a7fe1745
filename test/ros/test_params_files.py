"""The params files hold the nodes' defaults: each value equals its ParamSpec's default.

Parameter defaults live once, in the nodes' specs (name, default, description, range); the
shipped YAML files are what a user copies and edits, so they must not drift from them."""

from __future__ import annotations

import pytest
import yaml

from topo_spn.config_files import find_config
from topo_spn.ros import inference_node, mapper_node


@pytest.mark.parametrize(("file", "node", "module"), [("topo_mapper.yaml", "topo_mapper", mapper_node), ("spn_inference.yaml", "spn_inference", inference_node)])
def test_every_value_in_a_params_file_is_the_nodes_default(file, node, module) -> None:
    values = yaml.safe_load(find_config(file).read_text())[f"/**/{node}"]["ros__parameters"]
    defaults = {spec.name: spec.default for spec in module._parameter_specs()}
    unknown = sorted(set(values) - set(defaults))
    assert not unknown, f"{file} sets undeclared parameters {unknown}"
    differing = {name: (value, defaults[name]) for name, value in values.items() if value != defaults[name]}
    assert not differing, f"{file} differs from the declared defaults (file, spec): {differing}"
