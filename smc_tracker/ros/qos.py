"""
Publishers and subscriptions whose QoS the user sets with ROS's own mechanism.

Every endpoint made here is created with :class:`rclpy.qos_overriding_options.
QoSOverridingOptions`, so rclpy declares read-only parameters

``qos_overrides.<resolved topic>.<publisher|subscription>[_<entity_id>].<policy>``

for history, depth, reliability and durability, whose values (from a
``--params-file`` or ``-p``) replace the code's profile before the endpoint
exists. Example, a robot publishing best-effort odometry under ``/robot1``::

    /**/smc_controller:
      ros__parameters:
        qos_overrides./robot1/odom.subscription.reliability: best_effort

The topic in the name is the resolved one (namespace and remapping applied).
An endpoint also logs, once, why it does not connect when the other side
offers or requests an incompatible QoS, naming the parameter to set.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile,
                       ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.subscription import Subscription
from smc_tracker.interface import QosSpec

__all__ = ['POLICIES', 'POLICY_HINTS', 'incompatible_text', 'profile', 'overriding_options',
           'override_name', 'check_profile',
           'create_publisher', 'create_subscription', 'unused_overrides']

# the policies a user may override (deadline, lifespan and liveliness stay the code's)
POLICIES: tuple[QoSPolicyKind, ...] = (QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH,
                                       QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY)


def check_profile(qos: QoSProfile) -> SetParametersResult:
    """Validate a profile after the overrides: keep_last needs a depth >= 1."""
    if qos.history == HistoryPolicy.KEEP_LAST and qos.depth < 1:
        return SetParametersResult(
            successful=False, reason=f'depth must be >= 1 with history keep_last, got {qos.depth}')
    return SetParametersResult(successful=True)


def overriding_options(entity_id: str | None = None,
                       policies: Sequence[QoSPolicyKind] = POLICIES,
                       callback: Callable[[QoSProfile], SetParametersResult] | None = None
                       ) -> QoSOverridingOptions:
    """Return QoSOverridingOptions for ``policies``, checked by :func:`check_profile`."""
    return QoSOverridingOptions(list(policies), callback=callback or check_profile,
                                entity_id=entity_id)


def override_name(node: Node, topic: str, kind: str, policy: str,
                  entity_id: str | None = None) -> str:
    """Return the parameter overriding ``policy`` of the ``kind`` endpoint on ``topic``."""
    if kind not in ('publisher', 'subscription'):
        msg = f"kind must be 'publisher' or 'subscription', got {kind!r}"
        raise ValueError(msg)  # programming error: the calling node names the endpoint kind
    suffix = '' if entity_id is None else f'_{entity_id}'
    return f'qos_overrides.{node.resolve_topic_name(topic)}.{kind}{suffix}.{policy}'


def _incompatible_logger(node: Node, topic: str, kind: str, entity_id: str | None,
                         tolerated: Sequence[str] = ()) -> Callable[[Any], None]:
    warned: list[bool] = []

    def log(status: Any) -> None:
        policy = _policy_name(getattr(status, 'last_policy_kind', None))
        if warned or policy in tolerated:
            return
        warned.append(True)
        node.get_logger().warning(incompatible_text(node, topic, kind, policy, entity_id))
    return log


# the values a user may give each overridable policy, and when each is the one to set
POLICY_HINTS: dict[str, str] = {
    'RELIABILITY': 'reliable or best_effort (best_effort for a sensor-data publisher)',
    'DURABILITY': 'volatile or transient_local (volatile for a publisher that keeps no '
                  'history)',
    'HISTORY': 'keep_last or keep_all',
    'DEPTH': 'an integer >= 1',
}


def incompatible_text(node: Node, topic: str, kind: str, policy: str,
                      entity_id: str | None = None) -> str:
    """Return the warning for an incompatible ``policy``: the parameter and its valid values."""
    other = 'publisher offers' if kind == 'subscription' else 'subscription requests'
    head = (f'{node.resolve_topic_name(topic)}: a {other} an incompatible QoS '
            f'(policy {policy}); no messages will pass between them.')
    if policy not in POLICY_HINTS:   # deadline, liveliness, ...: not overridable here
        return (f'{head} The policy {policy} is not overridable; the overridable ones '
                f'are {", ".join(p.lower() for p in POLICY_HINTS)}')
    param = override_name(node, topic, kind, policy.lower(), entity_id)
    return f'{head} Set the parameter {param} to {POLICY_HINTS[policy]}'


def _policy_name(kind: Any) -> str:
    """Name of a QoS policy kind given as the enum or its integer value."""
    try:
        return QoSPolicyKind(int(kind)).name
    except (TypeError, ValueError):
        return str(getattr(kind, 'name', kind))


def create_subscription(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                        qos: QoSProfile | QosSpec, *, entity_id: str | None = None,
                        policies: Sequence[QoSPolicyKind] = POLICIES,
                        event_callbacks: SubscriptionEventCallbacks | None = None,
                        tolerated: Sequence[str] = (), events: bool = True,
                        **kwargs: Any) -> Subscription:
    """
    ``node.create_subscription`` with QoS overrides and an incompatible-QoS warning.

    ``qos`` is the code's profile (a copy is overridden); ``kwargs`` go to
    rclpy (``raw=True``, ``callback_group``). Given ``event_callbacks`` keep
    their own ``incompatible_qos`` handler if they have one. ``tolerated``:
    policy names (``'DURABILITY'``) whose incompatibility is not warned of
    (another subscription of the node reads such publishers). ``events``
    False: no event handler at all (not even rclpy's defaults), for a
    subscription the node destroys while it spins: the events executor could
    otherwise take a QoS event queued for a handler already destroyed
    (``InvalidHandle``, and the node exits 1).
    """
    if not events:
        callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
    else:
        callbacks = event_callbacks or SubscriptionEventCallbacks()
        if callbacks.incompatible_qos is None:
            callbacks.incompatible_qos = _incompatible_logger(node, topic, 'subscription',
                                                              entity_id, tolerated)
    return node.create_subscription(
        msg_type, topic, callback, _copy(qos),
        qos_overriding_options=overriding_options(entity_id, policies),
        event_callbacks=callbacks, **kwargs)


def create_publisher(node: Node, msg_type: Any, topic: str, qos: QoSProfile | QosSpec, *,
                     entity_id: str | None = None,
                     policies: Sequence[QoSPolicyKind] = POLICIES,
                     event_callbacks: PublisherEventCallbacks | None = None,
                     **kwargs: Any) -> Publisher:
    """``node.create_publisher`` with QoS overrides and an incompatible-QoS warning."""
    events = event_callbacks or PublisherEventCallbacks()
    if events.incompatible_qos is None:
        events.incompatible_qos = _incompatible_logger(node, topic, 'publisher', entity_id)
    return node.create_publisher(
        msg_type, topic, _copy(qos),
        qos_overriding_options=overriding_options(entity_id, policies),
        event_callbacks=events, **kwargs)


def profile(spec: QosSpec) -> QoSProfile:
    """Return the rclpy profile of an interface :class:`~smc_tracker.interface.QosSpec`."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE))


def _copy(qos: QoSProfile | QosSpec) -> QoSProfile:
    """Return a copy (rclpy overrides the profile it is given in place)."""
    if isinstance(qos, QosSpec):
        return profile(qos)
    return QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                      durability=qos.durability, deadline=qos.deadline, lifespan=qos.lifespan,
                      liveliness=qos.liveliness,
                      liveliness_lease_duration=qos.liveliness_lease_duration,
                      avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def unused_overrides(node: Node, warn: bool = True) -> list[str]:
    """
    Return the ``qos_overrides.*`` values given to ``node`` that no endpoint declared.

    Call it once the node has made all its endpoints: such a value changes
    nothing (a topic name without the namespace, a typo, a policy that is
    not overridable). With ``warn``, one warning names them and the declared
    ones.
    """
    given = [n for n in getattr(node, '_parameter_overrides', {})
             if n.startswith('qos_overrides.')]
    unused = sorted(n for n in given if not node.has_parameter(n))
    if unused and warn:
        declared = sorted(f'qos_overrides.{n}' for n in node.get_parameters_by_prefix(
            'qos_overrides'))
        node.get_logger().warning(
            f'QoS overrides that match no endpoint of this node (they change nothing): '
            f'{", ".join(unused)}; the node has: {", ".join(declared) or "none"}')
    return unused
