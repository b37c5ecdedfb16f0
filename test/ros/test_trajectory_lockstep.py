"""
Lockstep through the trajectory topic: the ROS run equals the offline simulation to 1e-9 m.

No reference_publisher here: the probe publishes Condition 2 once, as a whole
trajectory (``trajectory``, transient local, start stamp 0), and the
controller samples it at every odometry stamp (the time snapped to k dt).
The robot is the package's ``sim_robot`` in lockstep on simulation time.
"""

from __future__ import annotations

import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import (claim_domain, CONFIG, start_node, stop_node, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.core.trajectory import from_reference
from smc_tracker.params import load_config
from smc_tracker.wire import decode, encode
from std_msgs.msg import Float64MultiArray
from test_lockstep import QuatReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
pytestmark = pytest.mark.ros

DURATION = 6.0   # [s] of Condition 2


@pytest.mark.load_tolerant   # a lockstep run
@pytest.mark.ros
def test_lockstep_through_the_trajectory_topic_equals_offline() -> None:
    cfg = load_config(CONFIG)
    assert cfg.trajectory_name == 'condition2' and cfg.dt == 0.01
    k_steps = int(round(DURATION / cfg.dt))
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    common = {'lockstep': True, 'use_sim_time': True}
    with claim_domain() as domain:
        procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                            extra_params=common)]
        try:
            with TestGraph(domain) as g:
                odom = g.subscribe('odom', Odometry)
                states = g.subscribe('controller_state', Float64MultiArray)
                active = g.subscribe('active_trajectory', MultiDOFJointTrajectory, latched)
                pub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
                sampled = from_reference(cfg.trajectory, 17.0, 0.05)
                pub.publish(encode.trajectory_to_msg(sampled, 0, 'odom'))
                assert wait_for_controller(g, 30.0)
                procs.append(start_node(
                    'smc_tracker.ros.robot_node', CONFIG, domain,
                    extra_params={**common, 'publish_clock': True, 'max_duration': DURATION,
                                  'lockstep_subscribers': 2}))
                g.wait_for_messages('odom', k_steps + 1, 120.0)
                wait_for(lambda: len([m for m in states if decode.controller_state_from_msg(m)
                                      ['status'] == ifc.STATUS_TRACKING]) >= k_steps,
                         10.0, g.spin_once)
                time.sleep(0.3)
                g.spin_for(0.3)
                track = [m for m in states
                         if decode.controller_state_from_msg(m)['status'] == ifc.STATUS_TRACKING]
                assert active and decode.time_to_ns(active[0].header.stamp) == 0
        finally:
            outs = []
            for p in procs:
                stop_node(p)
                outs.append(p.communicate()[0])
    assert 'tracking the trajectory from 0.000 s' in outs[0], outs[0][-2000:]
    seen: set[int] = set()
    odom = [m for m in odom if not (decode.time_to_ns(m.header.stamp) in seen
                                    or seen.add(decode.time_to_ns(m.header.stamp)))]
    # (seen once in CI beside other load: no odometry at all reached the probe although the
    # controller tracked; not reproduced in six runs, three beside two busy loops): the
    # counts and the robot's log say which side stopped
    assert len(odom) == k_steps + 1, (len(odom), len(states), len(active),
                                      outs[-1][-2000:] if len(outs) > 1 else 'no robot')
    ros = np.array([decode.odom_to_state(m)[1] for m in odom])
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    off = simulate(QuatReference(cfg.trajectory), [spec], DURATION, cfg.dt, backend='scalar',
                   yaw_through_quaternion=True)
    x = off.state[0]
    pos_err = np.hypot(ros[:, 0] - x[:, 0], ros[:, 1] - x[:, 1])
    s1 = np.array([decode.controller_state_from_msg(m)['s1'] for m in track[:k_steps]])
    print(f'lockstep via trajectory: max position difference {pos_err.max():.3e} m, max s1 '
          f'difference {np.max(np.abs(s1 - off.signals["s1"][0])):.3e} over {k_steps} steps')
    assert pos_err.max() <= 1e-9
    assert np.max(np.abs(s1 - off.signals['s1'][0])) <= 1e-9
    # the robot really moved along condition 2 (the comparison is not trivial)
    assert np.hypot(*(ros[-1, :2] - ros[0, :2])) > 5.0
