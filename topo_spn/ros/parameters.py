"""Declared, documented, validated node parameters (as nav2 nodes declare theirs).

Each node lists its parameters once as :class:`ParamSpec` s: name, default, description and
the valid range or choices. :func:`declare` declares them with a ParameterDescriptor (so
``ros2 param describe`` shows the description and the range) and installs a
set-parameters callback that rejects invalid values with a reason, at start-up
(``--ros-args --params-file`` / ``-p``) and at run time alike.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from topo_spn.ros.errors import RosError


class ParameterValueError(RosError, ValueError):
    """A parameter given at start-up has an invalid value."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(name=self.name, description=self.description, read_only=self.read_only)
        if self.choices:
            descriptor.additional_constraints = "one of: " + ", ".join(self.choices)
        if self.min_value is not None or self.max_value is not None:
            low = self.min_value if self.min_value is not None else -1e18
            high = self.max_value if self.max_value is not None else 1e18
            if isinstance(self.default, bool) or not isinstance(self.default, (int, float)):
                raise TypeError(f"parameter {self.name}: a range needs a numeric default")
            if isinstance(self.default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        return descriptor

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is invalid, or None. (rclpy checks ranges itself; this adds choices
        and gives a readable reason for ranges, which rclpy reports tersely.)"""
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {', '.join(self.choices)}; got {value!r}"
        if self.min_value is not None and isinstance(value, (int, float)) and value < self.min_value:
            return f"{self.name} must be >= {self.min_value}; got {value}"
        if self.max_value is not None and isinstance(value, (int, float)) and value > self.max_value:
            return f"{self.name} must be <= {self.max_value}; got {value}"
        return None


ChangeHandler = Callable[[list[Parameter], dict[str, Any]], str | None]
"""``(changed parameters, every parameter's value after the change) -> None to accept, or
the reason to refuse``: a node applies the change (e.g. loads a new model file) or refuses it."""


def declare(node: Node, specs: Sequence[ParamSpec], on_change: ChangeHandler | None = None) -> dict[str, Any]:
    """Declare ``specs`` on ``node``; return their current values.

    Raises :class:`ParameterValueError` when a start-up value is invalid (the node should
    then exit with that message). Later changes are validated by the installed callback,
    then offered to ``on_change``, which may still refuse them with a reason (the
    set-parameters call then fails with it and nothing changes); accepted changes are
    written into the returned dict, so it stays current.
    """
    by_name = {spec.name: spec for spec in specs}
    values: dict[str, Any] = {}
    for spec in specs:
        try:
            parameter = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except Exception as exc:  # rclpy raises InvalidParameterValueException / type errors
            raise ParameterValueError(f"parameter {spec.name}: {exc}") from exc
        if (reason := spec.problem(parameter.value)) is not None:
            raise ParameterValueError(reason)
        values[spec.name] = parameter.value

    def validate(parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is not None and (reason := spec.problem(parameter.value)) is not None:
                node.get_logger().warning(f"rejected parameter change: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        proposed = {**values, **{parameter.name: parameter.value for parameter in parameters}}
        if on_change is not None and (reason := on_change(parameters, proposed)) is not None:
            node.get_logger().warning(f"rejected parameter change: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        values.update(proposed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    return values
