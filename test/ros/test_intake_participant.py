"""The controller's trajectory and plan readers on a participant of their own (real DDS)."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.context import Context
import rclpy.executors
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.ros import intake_participant
from smc_tracker.ros.controller_node import SmcController
from smc_tracker.wire import encode
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

HANG = 60.0   # [s] wall: only a hang runs this long


def _readers(probe: rclpy.node.Node, topic: str, count: int) -> list:
    end = time.monotonic() + HANG
    infos: list = []
    while time.monotonic() < end:
        infos = probe.get_subscriptions_info_by_topic(topic)
        if len(infos) >= count and all(i.node_name != '_NODE_NAME_UNKNOWN_' for i in infos):
            break
        time.sleep(0.05)
    return infos


def test_readers_on_the_intake_participant_with_the_controllers_names_and_qos(
        ros_domain: int) -> None:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    over = 'qos_overrides./robot1/traj.subscription_volatile.reliability'
    node = SmcController(context=ctx, namespace='/robot1', cli_args=[
        '--ros-args', '-r', 'trajectory:=traj'],
        parameter_overrides=[Parameter(over, value='best_effort')])
    probe = rclpy.create_node('intake_probe', context=ctx, enable_rosout=False)
    try:
        host = node.intake_host
        assert host is not None and host.node.get_fully_qualified_name() == (
            '/robot1/smc_controller_intake')
        assert host.node.context is not node.context
        # the readers: on the intake node, under the controller's remapped name
        infos = _readers(probe, '/robot1/traj', 2)
        assert sorted(i.node_name for i in infos) == ['smc_controller_intake'] * 2
        assert _readers(probe, '/robot1/plan', 2)[0].node_name == 'smc_controller_intake'
        odom = _readers(probe, '/robot1/odom', 1)
        assert [i.node_name for i in odom] == ['smc_controller']
        # the override set on the controller applies to the volatile twin only
        rel = sorted(s.qos_profile.reliability for s in node._raw_subs
                     if s.topic_name == '/robot1/traj')
        assert rel == sorted([ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT])
        assert node.get_parameter(over).value == 'best_effort'
        # a trajectory published to the controller's name reaches its loop
        pub = probe.create_publisher(MultiDOFJointTrajectory, '/robot1/traj', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pub.publish(encode.trajectory_to_msg(from_reference(Circle(), 2.0, 0.05), 0, 'odom'))
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        end = time.monotonic() + HANG
        while time.monotonic() < end and not node.loop.trajs:
            executor.spin_once(timeout_sec=0.05)
            if node.raw_taker is not None and node.raw_taker.pending:
                node.raw_taker.deliver()
        assert len(node.loop.trajs) == 1 and node.loop.trajs[0].source == 'trajectory'
    finally:
        probe.destroy_node()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    # its last user gone, the intake participant ends
    assert not host.context.ok() and not host.thread.is_alive()
    assert intake_participant._INTAKE is None


def test_two_controllers_share_one_intake_and_it_can_be_switched_off(ros_domain: int) -> None:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    a = SmcController(context=ctx, namespace='/a')
    b = SmcController(context=ctx, namespace='/b')
    c = SmcController(context=ctx, namespace='/c', parameter_overrides=[
        Parameter('intake_participant', value=False)])
    probe = rclpy.create_node('intake_probe', context=ctx, enable_rosout=False)
    try:
        assert a.intake_host is b.intake_host is not None and a.intake_host.users == 2
        assert a.intake_host.node.get_fully_qualified_name() == '/a/smc_controller_intake'
        assert c.intake_host is None   # switched off: the readers are the node's own
        assert [i.node_name for i in _readers(probe, '/c/trajectory', 2)] == [
            'smc_controller'] * 2
        assert [i.node_name for i in _readers(probe, '/b/trajectory', 2)] == [
            'smc_controller_intake'] * 2
        host = a.intake_host
        a.destroy_node()
        assert host.context.ok() and host.users == 1   # b still reads on it
    finally:
        probe.destroy_node()
        b.destroy_node()
        c.destroy_node()
        rclpy.shutdown(context=ctx)
    assert not host.context.ok()
