"""
A one-point trajectory is an untimed go-to, timed at ``goto_speed``, not driven at the limits.

The core (``path_timing.time_goto``) is checked by hand-computed durations
(a straight segment under v_max and a_max, a turn of 15/8 |dtheta| / w_max);
the controller node, given a one-point ``trajectory`` message, starts the
reference at the robot and moves it at ``goto_speed``; in a closed loop on a
kinematic unicycle (the loop classes) the commands stay near that speed,
while the same goal as a static point is driven at the limits.
"""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from smc_tracker.core.path_timing import PlanLimits, time_goto
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig
from smc_tracker.ros.controller_node import SmcController
from smc_tracker.wire import encode

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

NS = 1_000_000_000


def _samples(st: SampledTrajectory, dt: float = 0.005) -> list[Reference]:
    return [st.sample(float(t)) for t in np.arange(0.0, st.duration + 0.5, dt)]


def test_goto_duration_is_the_hand_computed_one() -> None:
    lim = PlanLimits(v_max=0.5, a_max=1.0, w_max=1.0)
    # 4 m straight ahead: accelerate 0.125 m (0.5 s), cruise 3.75 m (7.5 s), brake 0.5 s
    st = time_goto((0.0, 0.0, 0.0, 0.0, 0.0), (4.0, 0.0, 0.0), lim)
    assert st.duration == pytest.approx(8.5, abs=0.01)
    refs = _samples(st)
    assert max(abs(r.v) for r in refs) <= 0.5 * 1.01
    assert (refs[-1].x, refs[-1].y, refs[-1].theta) == pytest.approx((4.0, 0.0, 0.0), abs=1e-9)
    # a turn on the spot of pi/2 at the end: 15/8 (pi/2) / 1 rad/s more
    st = time_goto((0.0, 0.0, 0.0, 0.0, 0.0), (4.0, 0.0, math.pi / 2), lim)
    assert st.duration == pytest.approx(8.5 + 15.0 / 8.0 * math.pi / 2, abs=0.01)
    refs = _samples(st)
    assert max(abs(r.w) for r in refs) <= 1.0 * 1.01
    assert refs[-1].theta == pytest.approx(math.pi / 2, abs=1e-9)
    # a goal at the robot: the turn alone
    st = time_goto((1.0, 2.0, 0.0, 0.0, 0.0), (1.0, 2.0, 1.0), lim)
    assert st.duration == pytest.approx(15.0 / 8.0 + 1e-6, abs=1e-9)
    assert max(math.hypot(r.x - 1.0, r.y - 2.0) for r in _samples(st)) == 0.0


def _one_point(x: float, y: float, theta: float) -> SampledTrajectory:
    return SampledTrajectory.from_points([Reference(0.0, x, y, theta, 0.0, 0.0, 0.0, 0.0)])


@pytest.fixture
def node(ros_domain: int) -> Iterator[SmcController]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    n = SmcController(context=ctx, cli_args=['--ros-args', '-p', 'output_mode:=cmd_vel',
                                             '-p', 'goto_speed:=0.4'])
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.shutdown(context=ctx)


def test_node_times_a_one_point_trajectory_at_goto_speed(node: SmcController) -> None:
    node.loop.on_odometry(NS, (0.0, 0.0, 0.0, 0.0, 0.0), 'odom', 1.0)
    node._on_trajectory(encode.trajectory_to_msg(_one_point(4.0, 0.0, 0.0), 0, 'odom'))
    assert len(node.loop.trajs) == 1
    st = node.loop.trajs[-1].traj
    refs = _samples(st)
    assert math.hypot(refs[0].x, refs[0].y) < 1e-9          # it starts at the robot
    assert max(abs(r.v) for r in refs) <= 0.4 * 1.01        # at goto_speed
    assert (refs[-1].x, refs[-1].y) == pytest.approx((4.0, 0.0), abs=1e-9)
    assert st.duration >= 4.0 / 0.4


def test_node_refuses_a_go_to_before_odometry(node: SmcController) -> None:
    node._on_trajectory(encode.trajectory_to_msg(_one_point(4.0, 0.0, 0.0), 0, 'odom'))
    assert not node.loop.trajs


def _closed_loop(traj: SampledTrajectory, seconds: float) -> list[float]:
    flat = defaults('smc_controller')
    loop = ControllerLoop(controller_params_from(flat).with_(dt=0.01),
                          LoopConfig(dt=0.01, cmd_vel_mode=True))
    loop.on_trajectory(0, 'odom', traj)
    x = y = th = v = w = 0.0
    speeds = []
    for k in range(int(seconds / 0.01)):
        stamp = NS + k * 10_000_000
        loop.on_odometry(stamp, (x, y, th, v, w), 'odom', stamp / NS)
        step = loop.tick(stamp, stamp / NS)
        v, w = step.v, step.w
        speeds.append(abs(v))
        x += v * 0.01 * math.cos(th + 0.005 * w)
        y += v * 0.01 * math.sin(th + 0.005 * w)
        th += w * 0.01
    return speeds


def test_closed_loop_go_to_stays_near_goto_speed() -> None:
    goto = time_goto((0.0, 0.0, 0.0, 0.0, 0.0), (4.0, 0.0, 0.0), PlanLimits(v_max=0.4))
    timed = _closed_loop(goto, 12.0)
    static = _closed_loop(_one_point(4.0, 0.0, 0.0), 12.0)
    assert max(timed) <= 0.4 * 1.25, max(timed)
    assert max(static) > 1.0, max(static)   # the point as it is: driven at the limits
