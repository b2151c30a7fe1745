"""Node callbacks that survive their input: any exception is logged and counted, not raised.

An exception escaping a subscription callback ends rclpy's spin and with it the node: one
malformed grid (a resolution of 1e-45, an origin of 1e300) stopped ``topo_mapper``. Inputs
the nodes can check are refused with a specific reason; this guard catches what no check
foresaw, logs it once with what the input was, counts it in the node's ``stats``
(published on /diagnostics) and lets the node go on with the next message. Services get the
same guard, answering the failure (:func:`answering`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

Callback = TypeVar("Callback", bound=Callable[..., Any])


def guarded(what: str) -> Callable[[Callback], Callback]:
    """Decorate a node method ``(self, msg)``; ``what`` names the input in the log line."""

    def wrap(method: Callback) -> Callback:
        @functools.wraps(method)
        def run(self, *args: Any) -> Any:
            try:
                return method(self, *args)
            except Exception as exc:  # the node must outlive any input
                self.stats["callback_errors"] += 1
                self.get_logger().error(f"ignored {what}: {type(exc).__name__}: {exc}")
                return None

        return run  # type: ignore[return-value]

    return wrap


def answering(what: str) -> Callable[[Callback], Callback]:
    """:func:`guarded` for a service callback ``(self, request, response)``: an unforeseen
    exception answers ``success=false`` with it instead of ending the node (a service
    callback that raises, or returns None as ``guarded`` does, ends the executor's spin)."""

    def wrap(method: Callback) -> Callback:
        @functools.wraps(method)
        def run(self, request: Any, response: Any) -> Any:
            try:
                return method(self, request, response)
            except Exception as exc:  # the node must outlive any request
                self.stats["callback_errors"] += 1
                self.get_logger().error(f"{what} failed: {type(exc).__name__}: {exc}")
                response.success, response.message = False, f"{type(exc).__name__}: {exc}"
                return response

        return run  # type: ignore[return-value]

    return wrap
