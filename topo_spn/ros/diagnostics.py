"""DiagnosticArray messages for /diagnostics (diagnostic_updater is not on PyPI).

A node keeps a dict of values and publishes one status
per period; this module only turns (level, message, values) into the message.
"""

from __future__ import annotations

from collections.abc import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def diagnostic_array(stamp: Time, node: str, task: str, level: bytes, message: str, values: Mapping[str, object]) -> DiagnosticArray:
    """One status named ``"NODE: TASK"``; ``node`` is the fully qualified node name, so that
    two robots' nodes in their namespaces (``/robot1/spn_inference``) stay apart."""
    status = DiagnosticStatus(level=level, name=f"{node}: {task}", message=message, hardware_id=node)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
