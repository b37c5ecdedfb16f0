"""
A plain (volatile) one-shot Path publisher moves the robot along the plan.

As ``ros2 topic pub --once /plan nav_msgs/msg/Path ...`` does with its default QoS
(reliable, volatile, depth 1). Controller and sim_robot in lockstep on /clock.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.qos import QoSProfile
from ros_helpers import (claim_domain, CONFIG, start_node, stop_node, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker.wire import decode
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros

DURATION = 6.0   # [s] simulated


@pytest.mark.load_tolerant   # a lockstep run
def test_volatile_plan_publisher_moves_the_robot_along_the_plan() -> None:
    common = {'lockstep': True, 'use_sim_time': True}
    plan = Path()
    plan.header.frame_id = 'odom'
    for i in range(16):   # 1.5 m along x, then the pose at rest
        ps = PoseStamped()
        ps.header.frame_id = 'odom'
        ps.pose.position.x = 0.1 * i
        ps.pose.orientation.w = 1.0
        plan.poses.append(ps)
    with claim_domain() as domain:
        procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                            extra_params=common)]
        try:
            with TestGraph(domain) as g:
                odom = g.subscribe('odom', Odometry)
                g.subscribe('controller_state', Float64MultiArray)
                assert wait_for_controller(g, 30.0)
                procs.append(start_node(
                    'smc_tracker.ros.robot_node', CONFIG, domain,
                    extra_params={**common, 'publish_clock': True, 'max_duration': DURATION,
                                  'lockstep_subscribers': 2}))
                assert g.wait_for_messages('odom', 1, 60.0)   # the robot waits, at rest
                pub = g.node.create_publisher(Path, 'plan', QoSProfile(depth=1))   # volatile
                assert wait_for(lambda: pub.get_subscription_count() >= 1, 20.0, g.spin_once)
                pub.publish(plan)                                       # once
                k_steps = int(round(DURATION / 0.01))
                g.wait_for_messages('odom', k_steps + 1, 120.0)
                time.sleep(0.2)
                g.spin_for(0.2)
        finally:
            outs = []
            for p in procs:
                stop_node(p)
                outs.append(p.communicate()[0])
    assert 'plan: ' in outs[0] and 'tracking the plan' in outs[0], outs[0][-2000:]
    last = decode.odom_to_state(odom[-1])[1]
    assert abs(last[0] - 1.5) < 0.05 and abs(last[1]) < 0.05, last
    assert max(abs(decode.odom_to_state(m)[1][1]) for m in odom) < 0.05   # along the plan's line
