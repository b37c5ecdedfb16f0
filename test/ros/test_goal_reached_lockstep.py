"""
goal_reached over DDS on simulated time: once per trajectory, never before its end.

The controller and ``sim_robot`` run in lockstep on /clock; the probe publishes the
whole trajectory (circle, arrive, parking) once and listens to ``goal_reached``
(std_msgs/Bool, transient local) and ``controller_state``. Default tolerances
(goal.xy_tolerance 0.25 m, goal.yaw_tolerance 0.25 rad, stopped 0.25 m/s, 0.25 rad/s).
"""

from __future__ import annotations

import math
import time

from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_helpers import (claim_domain, CONFIG, start_node, stop_node, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.core.trajectory import from_reference
from smc_tracker.params import trajectory_from
from smc_tracker.params.schema import defaults
from smc_tracker.wire import decode, encode
from std_msgs.msg import Bool, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.ros

DT = 0.01      # [s]
SETTLE = 4.0   # [s] simulated after the trajectory's end


def _reference(name: str):   # type: ignore[no-untyped-def]
    flat = defaults('reference_publisher')
    flat['trajectory'] = name
    return trajectory_from(flat)


@pytest.mark.load_tolerant   # a lockstep run
@pytest.mark.parametrize('name', ['circle', 'arrive', 'parking'])
def test_goal_reached_once_after_the_end(name: str) -> None:
    ref = _reference(name)
    duration = float(ref.duration)
    start = ref.sample(0.0)
    k_steps = int(round((duration + SETTLE) / DT))
    latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    common = {'lockstep': True, 'use_sim_time': True, 'dt': DT}
    with claim_domain() as domain:
        # the first command waits for the probe's controller_state reader: every row heard
        procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                            extra_params={**common, 'lockstep_state_subscribers': 1})]
        try:
            with TestGraph(domain) as g:
                odom = g.subscribe('odom', Odometry)
                states = g.subscribe('controller_state', Float64MultiArray)
                active = g.subscribe('active_trajectory', MultiDOFJointTrajectory, latched)
                goal = g.subscribe(ifc.GOAL_REACHED, Bool, latched)
                pub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
                pub.publish(encode.trajectory_to_msg(from_reference(ref, duration, 0.05), 0,
                                                     'odom'))
                assert wait_for_controller(g, 30.0)
                procs.append(start_node(
                    'smc_tracker.ros.robot_node', CONFIG, domain,
                    extra_params={**common, 'publish_clock': True,
                                  'max_duration': duration + SETTLE,
                                  'lockstep_subscribers': 2, 'initial.x': float(start.x),
                                  'initial.y': float(start.y),
                                  'initial.theta': float(start.theta)}))
                g.wait_for_messages('odom', k_steps + 1, 240.0)
                wait_for(lambda: sum(decode.controller_state_from_msg(m)['status']
                                     == ifc.STATUS_TRACKING for m in states) >= k_steps,
                         120.0, g.spin_once)   # a hang
                time.sleep(0.3)
                g.spin_for(0.3)
        finally:
            outs = []
            for p in procs:
                stop_node(p)
                outs.append(p.communicate()[0])
    rows = [decode.controller_state_from_msg(m) for m in states]
    rows = [r for r in rows if r['status'] == ifc.STATUS_TRACKING]
    assert len(rows) >= k_steps, (len(rows), k_steps, outs[0][-2000:])
    assert [m.data for m in goal] == [False, True], outs[0][-2000:]   # once, after a clear
    flags = [r['goal_reached'] for r in rows]
    first = flags.index(1.0)
    assert all(f == 0.0 for f in flags[:first]) and all(f == 1.0 for f in flags[first:])
    # never before the reference ended (the state's t is the trajectory time in lockstep)
    assert rows[first]['t'] > duration, (rows[first]['t'], duration)
    assert outs[0].count('goal reached at') == 1
    # tracking feedback against an independent computation: the odometry of each row's
    # stamp and the package's reference sampled at the trajectory time
    start_ns = decode.time_to_ns(active[0].header.stamp)
    poses = {decode.odom_to_state(m)[0]: decode.odom_to_state(m)[1] for m in odom}
    worst = 0.0
    for r in rows:
        stamp = int(round(r['t'] * 1e9))
        x, y, theta = poses[stamp][:3]
        rr = ref.sample((stamp - start_ns) / 1e9)
        dx, dy = x - rr.x, y - rr.y
        cross = -math.sin(rr.theta) * dx + math.cos(rr.theta) * dy
        along = math.cos(rr.theta) * dx + math.sin(rr.theta) * dy
        worst = max(worst, abs(r['cross_track'] - cross), abs(r['along_track'] - along))
    assert worst < 1e-3, worst
    assert rows[0]['remaining_time'] == pytest.approx(duration - (rows[0]['t'] - start_ns
                                                                  / 1e9), abs=1e-6)
    assert rows[-1]['remaining_distance'] == 0.0 and rows[-1]['remaining_time'] == 0.0
    print(f'{name}: feedback agrees within {worst:.2e} m')
    print(f'{name}: duration {duration:.2f} s, goal reached at {rows[first]["t"]:.2f} s')
