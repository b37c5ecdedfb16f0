"""
The reference publisher over DDS: the start it sends, and the announced start it follows.

The probe plays robot and controller: one odometry stamp starts the run; the
``trajectory`` then carries that stamp as its start, and every ``reference``
point and the ``reference_path`` count from it. An ``active_trajectory`` of
the same trajectory with a later start (a controller that re-timed it) moves
the stream and the path to that start; one of another trajectory changes
nothing. Checked on stamps and identities only (no timing).
"""

from __future__ import annotations

import time

from nav_msgs.msg import Odometry, Path as PathMsg
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import claim_domain, CONFIG, start_node, stop_all, TestGraph, wait_for
from smc_tracker import interface as ifc
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.wire import decode, encode
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # stamps and identities

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _start_of(m: MultiDOFJointTrajectory) -> int:
    """Stamp minus time_from_start [ns] of a streamed point: the start it counts from."""
    tfs = m.points[0].time_from_start
    return decode.time_to_ns(m.header.stamp) - (int(tfs.sec) * ifc.NS + int(tfs.nanosec))


def test_the_publisher_sends_its_start_and_follows_the_announced_one() -> None:
    with claim_domain() as domain, TestGraph(domain) as g:
        refs = g.subscribe('reference', MultiDOFJointTrajectory)
        trajs = g.subscribe('trajectory', MultiDOFJointTrajectory, LATCHED)
        paths = g.subscribe('reference_path', PathMsg, LATCHED)
        odom_pub = g.node.create_publisher(Odometry, 'odom', 10)
        active_pub = g.node.create_publisher(MultiDOFJointTrajectory,
                                             ifc.ACTIVE_TRAJECTORY, LATCHED)
        proc = start_node('smc_tracker.ros.reference_node', CONFIG, domain,
                          extra_params={'duration': 30.0})
        try:
            assert wait_for(lambda: odom_pub.get_subscription_count() >= 1, 30.0, g.spin_once)
            start = time.time_ns()                   # the stamp of the robot's odometry
            deadline = time.monotonic() + 40.0
            while not trajs:
                odom_pub.publish(encode.state_to_odom((0.0, 0.0, 0.0, 0.0, 0.0), start))
                g.spin_for(0.05)
                assert time.monotonic() < deadline, 'no trajectory after 40 s of odometry'
            assert decode.time_to_ns(trajs[0].header.stamp) == start   # the absolute start
            assert wait_for(lambda: len(refs) >= 10, 60.0, g.spin_once)
            assert {_start_of(m) for m in refs} == {start}
            assert wait_for(lambda: bool(paths)
                            and decode.time_to_ns(paths[-1].header.stamp) == start,
                            60.0, g.spin_once)
            p = paths[-1].poses[3]
            assert decode.time_to_ns(p.header.stamp) - start == ifc.sec_to_ns(3 * 0.05)
            # the controller re-timed it 0.3 s later: stream and path follow
            later = start + ifc.sec_to_ns(0.3)
            moved = trajs[0]
            moved.header.stamp = encode.ns_to_time(later)
            active_pub.publish(moved)
            assert wait_for(lambda: _start_of(refs[-1]) == later, 60.0, g.spin_once)
            first = next(i for i, m in enumerate(refs) if _start_of(m) == later)
            assert wait_for(lambda: decode.time_to_ns(paths[-1].header.stamp) == later, 10.0,
                            g.spin_once)
            # another trajectory announced (a plan): not followed
            other = encode.trajectory_to_msg(from_reference(Circle(), 5.0, 0.05),
                                             start + ifc.sec_to_ns(1.0), 'odom')
            active_pub.publish(other)
            n = len(refs)
            assert wait_for(lambda: len(refs) >= n + 30, 60.0, g.spin_once)
        finally:
            out = stop_all([proc])[0]
    assert {_start_of(m) for m in refs[:first]} == {start}
    assert {_start_of(m) for m in refs[first:]} == {later}
    assert len(trajs) == 1                           # sent once
    assert 'the controller tracks from' in out and 'is not this reference' in out, out
