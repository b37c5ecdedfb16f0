"""
A live speed limit over DDS (lockstep, /clock): the trajectory is re-timed, not clipped.

Circle at 1 m/s, 8 s; a limit of 0.5 m/s is published on ``speed_limit`` once the
probe has seen 3 s of odometry. From the step the controller applies it
(``controller_state.time_scale`` < 1): the cmd_vel speed stays within the limit + 2 %,
the cross-track error within the largest of a run without the limit, and the
trajectory ends later by what the scale says.
"""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_helpers import (claim_domain, CONFIG, start_node, stop_node, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.wire import decode, encode
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.ros

DT = 0.01
LIMIT = 0.5          # [m/s] half the circle's speed
AT = 3.0             # [s] of odometry before the limit is published
CIRCLE = Circle(duration=8.0)


def _run(limit: bool, sim: float) -> tuple[list[dict[str, float]], list[Any], str]:
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    common = {'lockstep': True, 'use_sim_time': True, 'dt': DT}
    start = CIRCLE.sample(0.0)
    with claim_domain() as domain:
        procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                            extra_params={**common, 'output_mode': 'cmd_vel'})]
        try:
            with TestGraph(domain) as g:
                odom = g.subscribe('odom', Odometry)
                states = g.subscribe('controller_state', Float64MultiArray)
                cmds = g.subscribe('cmd_vel', TwistStamped)
                pub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
                lim = g.node.create_publisher(Float64, 'speed_limit', QoSProfile(depth=1))
                pub.publish(encode.trajectory_to_msg(
                    from_reference(CIRCLE, CIRCLE.duration, 0.05), 0, 'odom'))
                assert wait_for_controller(g, 30.0)
                procs.append(start_node(
                    'smc_tracker.ros.robot_node', CONFIG, domain,
                    extra_params={**common, 'publish_clock': True, 'max_duration': sim,
                                  'lockstep_subscribers': 2, 'input_mode': 'velocity',
                                  'initial.x': start.x, 'initial.y': start.y,
                                  'initial.theta': start.theta}))
                k_steps = int(round(sim / DT))
                if limit:
                    assert wait_for(lambda: lim.get_subscription_count() >= 1, 20.0,
                                    g.spin_once)
                    assert wait_for(lambda: len(odom) >= int(AT / DT), 120.0, g.spin_once)
                    lim.publish(Float64(data=LIMIT))
                g.wait_for_messages('odom', k_steps + 1, 240.0)
                wait_for(lambda: len(cmds) >= k_steps, 10.0, g.spin_once)
                time.sleep(0.3)
                g.spin_for(0.3)
        finally:
            outs = []
            for p in procs:
                stop_node(p)
                outs.append(p.communicate()[0])
    rows = [decode.controller_state_from_msg(m) for m in states]
    return [r for r in rows if r['status'] == ifc.STATUS_TRACKING], list(cmds), outs[0]


@pytest.mark.load_tolerant   # two lockstep runs
def test_speed_limit_re_times_the_trajectory() -> None:
    base, _cmds0, _out0 = _run(False, 10.0)
    rows, cmds, out = _run(True, 16.0)
    assert 'speed limit 0.5 m/s' in out, out[-2000:]
    applied = next(i for i, r in enumerate(rows) if r['time_scale'] < 1.0)
    t_apply = rows[applied]['t']
    start = rows[0]['t']
    assert rows[applied]['time_scale'] == pytest.approx(LIMIT / CIRCLE.speed, rel=1e-3)
    assert all(r['time_scale'] == rows[applied]['time_scale'] for r in rows[applied:])
    # the commanded speed from then on
    after = [c for c in cmds if decode.time_to_ns(c.header.stamp) >= int(round(t_apply * 1e9))]
    assert after and max(abs(c.twist.linear.x) for c in after) <= LIMIT * 1.02
    # the path error: within the largest of the run without the limit (after its start-up)
    worst_base = max(abs(r['cross_track']) for r in base if r['t'] - base[0]['t'] > 1.0)
    worst = max(abs(r['cross_track']) for r in rows[applied:])
    assert worst <= worst_base, (worst, worst_base)
    # the end: t_apply + (duration - tau_apply) / scale, within a step
    tau_apply = t_apply - start
    expected = t_apply + (CIRCLE.duration - tau_apply) / rows[applied]['time_scale']
    end = next(r['t'] for r in rows if r['remaining_time'] == 0.0)
    assert abs(end - expected) <= 2 * DT, (end, expected)
    assert end - start > CIRCLE.duration + 2.0
    fastest = max(abs(c.twist.linear.x) for c in after)
    print(f'limit applied at {tau_apply:.2f} s, end {end - start:.2f} s (without: '
          f'{CIRCLE.duration:.2f} s), max cmd speed {fastest:.4f} m/s, cross-track '
          f'{worst:.2e} m (without the limit {worst_base:.2e} m)')
