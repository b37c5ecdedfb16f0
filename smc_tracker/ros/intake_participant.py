"""
The trajectory and plan readers on a DDS participant of their own.

A large message (a 200,000-point trajectory is some 37 MB) is reassembled by
the receive threads of the participant its reader belongs to. The odometry
that starts each control step (``trigger: odom``) arrives through the same
threads and waits behind it: some 50 to 100 ms without a command on two
cores (``bench/bench_large_messages.py``, with ``--intake node`` for the
readers on the controller's own participant). The controller's raw
trajectory and plan readers are therefore made on a second rclpy context in
the same process (rclpy makes one participant per context), shared by every
controller of the process (a fleet's): :func:`acquire` returns it,
:meth:`Intake.release` ends it with its last user.

The reader's topic is resolved and its QoS overridden on the controller's
own node, so the controller's remappings and ``qos_overrides.*`` parameters
apply as for its other endpoints; the reader is made on the intake node
under the resolved name. A thread spins the intake node for its event
handlers (the incompatible-QoS warning); its messages are taken by
:mod:`smc_tracker.ros.raw_take`, never by an executor.
"""

from __future__ import annotations

import queue
import threading
from typing import Any, Callable, Sequence

import rclpy
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos_overriding_options import _declare_qos_parameters
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from smc_tracker.interface import QosSpec
from smc_tracker.ros import qos as rq

__all__ = ['Intake', 'acquire']

_LOCK = threading.Lock()
_INTAKE: Intake | None = None
_SPIN = 0.1   # [s] wall: the event thread's wait (the latency of a shutdown)


class Intake:
    """A second context, its node and the thread that runs the node's event handlers."""

    def __init__(self, name: str, namespace: str, domain_id: int) -> None:
        """Start the context on ``domain_id`` and the node ``namespace``/``name``."""
        self.users = 0
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, namespace=namespace, context=self.context,
                         start_parameter_services=False, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.stopping = threading.Event()
        # readers to destroy, each with the event set once done: the thread destroys them
        # between two waits (no handle of the executor's wait set goes under it)
        self.doomed: queue.SimpleQueue[tuple[Subscription, threading.Event]] = (
            queue.SimpleQueue())
        self.wake = self.node.create_guard_condition(lambda: None)
        self.thread = threading.Thread(target=self._spin, name='intake_events', daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stopping.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=_SPIN)
            except Exception:  # noqa: BLE001 (the context shut down under the wait)
                if self.context.ok():
                    raise
                return
            finally:
                self._destroy_doomed()

    def _destroy_doomed(self) -> None:
        while not self.doomed.empty():
            sub, done = self.doomed.get()
            mine = list(self.node.waitables)
            handlers: list[Any] = list(getattr(sub, 'event_handlers', ()))
            for handler in handlers:
                if handler in mine:
                    self.node.remove_waitable(handler)
            sub.destroy()
            done.set()

    def subscribe(self, owner: Node, msg_type: Any, topic: str,
                  callback: Callable[[Any], None], qos: QosSpec, *,
                  entity_id: str | None = None,
                  tolerated: Sequence[str] = ()) -> Subscription:
        """
        Make a raw reader of ``topic`` as ``owner`` names it, on the intake node.

        ``owner`` (the controller) resolves the topic and declares the
        ``qos_overrides.*`` parameters; its logger gives the incompatible-QoS
        warning (:func:`smc_tracker.ros.qos.create_subscription`'s rule).
        """
        resolved = owner.resolve_topic_name(topic)
        profile = rq._copy(qos)
        _declare_qos_parameters(Subscription, owner, resolved, profile,
                                rq.overriding_options(entity_id))
        events = SubscriptionEventCallbacks(incompatible_qos=rq._incompatible_logger(
            owner, topic, 'subscription', entity_id, tolerated))
        return self.node.create_subscription(msg_type, resolved, callback, profile,
                                             event_callbacks=events, raw=True)

    def destroy_subscription(self, sub: Subscription) -> None:
        """Destroy a reader made by :meth:`subscribe` (by the thread, between two waits)."""
        done = threading.Event()
        self.doomed.put((sub, done))
        if self.thread.is_alive() and self.thread is not threading.current_thread():
            self.wake.trigger()
            if done.wait(_SPIN * 50):
                return
        self._destroy_doomed()   # no thread (ended, or this one)

    def release(self) -> None:
        """Drop one user; the last one ends the node, the context and the thread."""
        global _INTAKE
        with _LOCK:
            self.users -= 1
            if self.users > 0:
                return
            if _INTAKE is self:
                _INTAKE = None
        self.stopping.set()   # the thread leaves its wait within _SPIN, then the node goes
        if self.thread is not threading.current_thread():
            self.thread.join(5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)


def acquire(owner: Node) -> Intake:
    """
    Return the process's intake participant (made with the first ``owner``'s name).

    The intake node is named ``<owner>_intake`` in ``owner``'s namespace and
    domain; every :func:`acquire` needs its :meth:`Intake.release`.
    """
    global _INTAKE
    with _LOCK:
        if _INTAKE is None or not _INTAKE.context.ok():
            _INTAKE = Intake(f'{owner.get_name()}_intake', owner.get_namespace(),
                             owner.context.get_domain_id())
        _INTAKE.users += 1
        return _INTAKE
