"""smc_tracker.ros.qos: endpoints whose QoS the qos_overrides parameters set (issue 12)."""

from __future__ import annotations

from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import InvalidQosOverridesError
from ros_helpers import claim_domain
from smc_tracker.ros import qos

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]


@pytest.mark.ros
def test_overrides_reach_the_endpoints() -> None:
    base = 'qos_overrides./robot1/odom'
    with claim_domain() as domain:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = rclpy.create_node(
                'q', namespace='/robot1', context=ctx, enable_rosout=False,
                parameter_overrides=[
                    Parameter(f'{base}.subscription.reliability', value='best_effort'),
                    Parameter(f'{base}.publisher.durability', value='transient_local'),
                    Parameter(f'{base}.publisher.depth', value=3),
                    Parameter('qos_overrides./robot1/bad.publisher.depth', value=0),
                    Parameter('qos_overrides./odom.subscription.reliability',
                              value='best_effort')])
            sub = qos.create_subscription(node, Odometry, 'odom', lambda m: None,
                                          QoSProfile(depth=10))
            pub = qos.create_publisher(node, Odometry, 'odom', QoSProfile(depth=10))
            assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
            assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
            assert pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            assert pub.qos_profile.depth == 3
            name = qos.override_name(node, 'odom', 'subscription', 'reliability')
            assert name == f'{base}.subscription.reliability'
            assert node.get_parameter(name).value == 'best_effort'
            assert node.describe_parameter(name).read_only
            # the policies a user may set are declared, with the code's values
            assert node.get_parameter(f'{base}.subscription.history').value == 'keep_last'
            assert node.get_parameter(f'{base}.subscription.depth').value == 10
            with pytest.raises(InvalidQosOverridesError, match='depth must be >= 1'):
                qos.create_publisher(node, Odometry, 'bad', QoSProfile(depth=10))
            # without the namespace: matches no endpoint, reported
            assert qos.unused_overrides(node) == ['qos_overrides./odom.subscription.reliability']
            with pytest.raises(ValueError, match="kind must be 'publisher' or 'subscription'"):
                qos.override_name(node, 'odom', 'service', 'depth')
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)


def test_qos_override_declarations_are_not_parameter_changes() -> None:
    """Declaring qos_overrides.* (an endpoint) passes nothing to on_change; a gain does."""
    from smc_tracker.params import controller_params_from
    from smc_tracker.ros.params import ParameterManager
    with claim_domain() as domain:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = rclpy.create_node('smc_controller', context=ctx, enable_rosout=False)
            changes: list[object] = []
            pm = ParameterManager(node, 'smc_controller', controller_params_from,
                                  changes.append)
            qos.create_publisher(node, Odometry, 'odom', QoSProfile(depth=10))
            qos.create_subscription(node, Odometry, 'odom', lambda m: None,
                                    QoSProfile(depth=10))
            assert any(n.startswith('qos_overrides.') for n in node._parameters)
            assert changes == []
            assert node.set_parameters([Parameter('k1', value=7.5)])[0].successful
            assert len(changes) == 1 and pm.value.k1 == 7.5
        finally:
            rclpy.shutdown(context=ctx)
