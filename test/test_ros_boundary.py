"""Only ``topo_spn/ros/`` imports rclpy: everything else (the SPNs, the mapper, bags, the
commands) must run and be tested without a ROS install behind it, and the ROS plumbing
(spin loops, QoS) must live in one place. Checked on the source, imports inside functions
included, so a lazy ``import rclpy`` in a command is caught too."""

from __future__ import annotations

import ast
from pathlib import Path

import topo_spn

PACKAGE = Path(topo_spn.__file__).parent
ROS = PACKAGE / "ros"


def _is_rclpy(module: str) -> bool:
    return module == "rclpy" or module.startswith("rclpy.")


def _imported_modules(node: ast.AST) -> list[str]:
    """The absolute modules an AST node imports: import statements, and
    ``importlib.import_module("...")`` / ``__import__("...")`` with a literal name."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        return [node.module] if node.level == 0 and node.module else []
    if isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
        name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
        if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
            return [node.args[0].value]
    return []


def rclpy_imports(path: Path) -> list[str]:
    """``path:line`` of every rclpy import anywhere in the module at ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    return [
        f"{path}:{node.lineno}"
        for node in ast.walk(tree)
        if any(_is_rclpy(module) for module in _imported_modules(node))
    ]


def test_the_check_finds_rclpy_imports_at_module_level_and_inside_functions(tmp_path):
    module = tmp_path / "module.py"
    module.write_text(
        "import os\nfrom . import rclpy\n\n"
        "def spin():\n    import rclpy\n\n"
        "def qos():\n    from rclpy.qos import QoSProfile\n\n"
        "def late():\n    import importlib\n    return importlib.import_module('rclpy.node')\n"
    )
    assert rclpy_imports(module) == [f"{module}:5", f"{module}:8", f"{module}:12"]
    assert rclpy_imports(ROS / "spinning.py")  # and in the package it walks


def test_no_module_outside_topo_spn_ros_imports_rclpy():
    modules = sorted(path for path in PACKAGE.rglob("*.py") if ROS not in path.parents)
    assert PACKAGE / "commands" / "record.py" in modules
    offenders = [hit for path in modules for hit in rclpy_imports(path)]
    assert offenders == [], f"rclpy imported outside topo_spn/ros/ (move that code there): {offenders}"
