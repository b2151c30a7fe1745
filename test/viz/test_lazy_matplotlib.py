"""matplotlib is a plotting dependency: the nodes, the mapper, the demo and the commands load
without it (the figures they draw import it when drawing), so that a robot running the nodes
never pays for it. Checked in a fresh interpreter, where nothing else imported it first."""

from __future__ import annotations

import subprocess
import sys

CORE = ("topo_spn.ros.mapper_node", "topo_spn.ros.inference_node", "topo_spn.mapping", "topo_spn.demo.pipeline", "topo_spn.cli")


def test_the_nodes_mapper_demo_and_commands_load_without_matplotlib() -> None:
    code = f"import sys\nfor name in {CORE!r}:\n    __import__(name)\nprint(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
