"""
``managed: true``: smc_controller as a lifecycle (managed) node, ``rclpy.lifecycle``.

The node offers the standard services ``<node>/change_state``,
``<node>/get_state``, ``<node>/get_available_states``,
``<node>/get_available_transitions`` and the ``<node>/transition_event``
topic, so a lifecycle manager (Nav2's ``lifecycle_manager`` with
``bond_timeout: 0``, ``ros2 lifecycle set``) drives it. Its parameters are
declared and checked when the node is made (an invalid value stops the
process, as for the plain node); its endpoints exist from then on, and:

- unconfigured, inactive: no odometry subscription (so no control step runs)
  and no timer (no ``controller_state``, no /diagnostics): nothing is
  published. The ``trajectory`` and ``plan`` subscriptions stay: a trajectory
  received while inactive is kept and tracked once active (a latched
  trajectory is not sent again).
- activate: the odometry subscription and the timers come back; tracking
  resumes on the next odometry (the reference where its time has got to).
- deactivate (and shutdown from active): one zero command, then inactive.
- configure, cleanup: accepted (nothing to build or release beyond the above).

The plain node (``managed: false``, the default) has none of this.
"""

from __future__ import annotations

from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from smc_tracker import interface as ifc
from smc_tracker.ros import qos as rq
from smc_tracker.ros.controller_node import SmcController

__all__ = ['ManagedSmcController', 'make_controller']


class ManagedSmcController(SmcController, LifecycleNode):
    """smc_controller with the ROS 2 lifecycle (``managed: true``); starts unconfigured."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        self.active = False
        super().__init__(**kwargs)
        # what steps the controller: the odometry (and the streamed points); kept to remake
        self._input_specs: list[tuple[Any, str, Any, Any, bool]] = []
        for sub in list(self.subscriptions):
            if sub.topic in (ifc.ODOM, ifc.REFERENCE, ifc.REFERENCE_FINISHED):
                self._input_specs.append((sub.msg_type, sub.topic, sub.callback,
                                          sub.qos_profile, sub.raw))
                self.destroy_subscription(sub)
        for timer in list(self.timers):
            timer.cancel()
        self.get_logger().info('managed: unconfigured; activate it to track '
                               '(ros2 lifecycle set <node> configure, then activate)')

    # transitions --------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Configure: the parameters were checked at start-up; nothing else to build."""
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate: subscribe to the odometry again, restart the timers."""
        for msg_type, topic, callback, qos, raw in self._input_specs:
            events = SubscriptionEventCallbacks(
                incompatible_qos=rq._incompatible_logger(self, topic, 'subscription', None))
            self.create_subscription(msg_type, topic, callback, qos, raw=raw,
                                     event_callbacks=events)
        for timer in list(self.timers):
            timer.reset()
        self.active = True
        self.get_logger().info('managed: active')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate: one zero command, then no input and no output."""
        self._go_inactive()
        self.get_logger().info('managed: inactive (one zero command sent)')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Clean up: back to unconfigured (the endpoints stay silent)."""
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState | None = None) -> Any:   # type: ignore[override]
        """
        Shut down: from active, one zero command; the process's final stop likewise.

        Called by the lifecycle's shutdown transition (``state`` given) and by
        ``run_node`` at exit (``state`` None): an inactive node publishes nothing.
        """
        if state is None:
            if self.active:
                SmcController.on_shutdown(self)
            return None
        if self.active:
            self._go_inactive()
        return TransitionCallbackReturn.SUCCESS

    # outputs: none unless active (a trajectory taken while inactive publishes nothing) ------
    def _emit(self, steps: list[Any]) -> None:
        if self.active:
            super()._emit(steps)

    def _flush(self) -> None:
        if self.active:
            super()._flush()

    def _go_inactive(self) -> None:
        if not self.active:
            return
        self.active = False
        for sub in list(self.subscriptions):
            if sub.topic in (ifc.ODOM, ifc.REFERENCE, ifc.REFERENCE_FINISHED):
                self.destroy_subscription(sub)
        for timer in list(self.timers):
            timer.cancel()
        self.loop.odoms.clear()                   # lockstep: nothing left to answer
        self.outbox.clear()
        now = max(0, self.get_clock().now().nanoseconds)
        self.cmd_pub.publish(self.stop_command(now))
        self.gate.sent += 1
        self.loop.catching_up = True   # tracking resumes within the catch-up bound
        self.gate.silence()            # silent until tracking resumes
        self.last_command = None


def make_controller(**kwargs: Any) -> Node:
    """
    Sliding-mode trajectory tracking controller (managed: true makes it a lifecycle node).

    Returns :class:`ManagedSmcController` if ``managed`` is true, else the
    plain :class:`SmcController` (the first line heads ``--help``).
    ``managed`` is read from the node's parameter overrides (params file,
    ``-p``) by a short-lived node of the same name without services; the
    node made then checks every parameter as usual.
    """
    quiet = {**kwargs, 'start_parameter_services': False, 'enable_rosout': False}
    probe = Node('smc_controller', **quiet)
    try:
        given = getattr(probe, '_parameter_overrides', {}).get('managed')
    finally:
        probe.destroy_node()
    managed = given is not None and given.value is True
    return (ManagedSmcController if managed else SmcController)(**kwargs)
