"""Lifecycle (managed) nodes as nav2 and slam_toolbox run them, starting by themselves too.

A managed node is unconfigured after construction; a lifecycle manager (nav2's
``lifecycle_manager``, or ``ros2 lifecycle set``) then configures and activates it. With the
``autostart`` parameter (default true) the node configures and activates itself at start-up,
so that it behaves as a plain node when nothing manages it.

rclpy lets an invalid *numeric* transition request escape the change_state service callback
as an exception, which ends the executor's spin and so the node (rclpy issue 1209): here
every request is checked against the transitions the current state offers, and refused with
a logged reason instead.

Subclasses put what they hold in :meth:`ManagedNode.configure_resources` /
:meth:`ManagedNode.release_resources` and what runs while active in :meth:`activate_work` /
:meth:`deactivate_work`; each returns None on success or the reason it failed.
"""

from __future__ import annotations

from lifecycle_msgs.srv import ChangeState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from topo_spn.ros.parameters import ParamSpec

AUTOSTART = ParamSpec("autostart", True, "configure and activate at start-up (false: wait for a lifecycle manager)", read_only=True)


class ManagedNode(LifecycleNode):
    """A lifecycle node with guarded transitions, logged once each, and autostart."""

    def __init__(self, name: str, **kwargs) -> None:
        super().__init__(name, **kwargs)
        guarded = self._service_change_state
        self._unguarded_change_state = guarded.callback
        guarded.callback = self._change_state_checked

    def start(self, autostart: bool) -> None:
        """Configure and activate now if ``autostart`` (call at the end of ``__init__``)."""
        if not autostart:
            self.get_logger().info("unconfigured: waiting for a lifecycle manager (autostart is false)")
            return
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    @property
    def is_active(self) -> bool:
        return self._state_machine.current_state[1] == "active"

    # ------------------------------------------------------------------ hooks
    def configure_resources(self) -> str | None:
        return None

    def release_resources(self) -> None:
        """Undo :meth:`configure_resources` (cleanup and shutdown)."""

    def activate_work(self) -> str | None:
        return None

    def deactivate_work(self) -> None:
        """Stop what :meth:`activate_work` started."""

    # ------------------------------------------------------------------ transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._outcome("configure", self.configure_resources())

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        super().on_activate(state)  # enables the lifecycle publishers: the work may publish at once
        problem = self.activate_work()
        if problem is not None:
            super().on_deactivate(state)
        return self._outcome("activate", problem)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.deactivate_work()
        super().on_deactivate(state)
        return self._outcome("deactivate", None)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release_resources()
        return self._outcome("cleanup", None)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if state.label == "active":
            self.deactivate_work()
        if state.label in ("active", "inactive"):
            self.release_resources()
        return self._outcome("shutdown", None)

    def _outcome(self, transition: str, problem: str | None) -> TransitionCallbackReturn:
        if problem is None:
            self.get_logger().info(f"{transition}: done, now {self._next_label(transition)}")
            return TransitionCallbackReturn.SUCCESS
        self.get_logger().error(f"{transition} failed: {problem}")
        return TransitionCallbackReturn.FAILURE

    @staticmethod
    def _next_label(transition: str) -> str:
        return {"configure": "inactive", "activate": "active", "deactivate": "inactive", "cleanup": "unconfigured"}.get(transition, "finalized")

    def _change_state_checked(self, request: ChangeState.Request, response: ChangeState.Response) -> ChangeState.Response:
        """The change_state service, refusing a transition the current state does not offer."""
        offered = {transition_id: label for transition_id, label, *_ in self._state_machine.available_transitions}
        asked = request.transition.label
        if asked not in offered.values() if asked else request.transition.id not in offered:
            state = self._state_machine.current_state[1]
            self.get_logger().warning(
                f"refused transition {asked or f'id {request.transition.id}'} in state {state}:"
                f" it offers {', '.join(sorted(offered.values())) or 'none'}"
            )
            response.success = False
            return response
        return self._unguarded_change_state(request, response)
