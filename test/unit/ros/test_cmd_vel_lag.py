"""
cmd_vel mode on a robot whose velocity loop lags its command (a first-order lag).

In-process on ``ControllerLoop`` (no rclpy): a robot at 1 m/s on a straight
line whose reference stops at once (the end of a trajectory at speed); the law
asks the deceleration limit, and the robot's speed follows its command through
dv/dt = (v_c - v) / tau. A command built as the measured speed plus one period
of acceleration (``cmd_vel_window`` 0, the default) asks that robot only T /
tau of the deceleration; integrated within the window it gets what is asked,
and a blocked robot gets at most vdot_max times the window above its speed.
"""

from __future__ import annotations

import math

import pytest
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig

NS = 1_000_000_000
P = 10_000_000            # [ns] odometry period (100 Hz)
T0 = 1_700_000_000 * NS   # [ns]
TAU = 0.03                # [s] the robot's velocity lag (< WINDOW)
WINDOW = 0.05             # [s] cmd_vel_window
DECEL = 3.0               # [m/s^2] the reference's deceleration (< vdot_max)


def _braking_line() -> SampledTrajectory:
    """Return a line along x: 1 m/s for 1 s, braking at DECEL to rest, then at rest."""
    pts, x, v = [], 0.0, 1.0
    for k in range(201):
        t = k * 0.01
        a = -DECEL if 1.0 <= t and v > 0.0 else 0.0
        pts.append(Reference(t, x, 0.0, 0.0, v, 0.0, a, 0.0))
        x += v * 0.01 + 0.5 * a * 0.01 ** 2
        v = max(0.0, v + a * 0.01)
    return SampledTrajectory.from_points(pts)


def _braking(window: float) -> tuple[float, float]:
    """Return (deceleration made, deceleration asked) [m/s^2], means over the braking."""
    flat = defaults('smc_controller')
    prm = controller_params_from(flat).with_(dt=0.01)
    loop = ControllerLoop(prm, LoopConfig(dt=0.01, cmd_vel_mode=True, cmd_vel_window=window))
    loop.on_trajectory(0, 'odom', _braking_line())
    s = [0.0, 0.0, 0.0, 1.0, 0.0]    # x, y, theta, v, w: on the line at its speed
    vs, asked = [], []
    for k in range(131):
        stamp = T0 + k * P
        loop.on_odometry(stamp, tuple(s), 'odom', stamp / NS, stamp)
        st = loop.tick(stamp, stamp / NS)
        assert st.cmd is not None and not st.held
        # the lagging robot: exact first-order response to the command over the period
        T = P / NS
        v = st.v + (s[3] - st.v) * math.exp(-T / TAU)
        w = st.w + (s[4] - st.w) * math.exp(-T / TAU)
        s[0] += 0.5 * (s[3] + v) * T * math.cos(s[2])
        s[1] += 0.5 * (s[3] + v) * T * math.sin(s[2])
        s[2] += 0.5 * (s[4] + w) * T
        s[3], s[4] = v, w
        vs.append(v)
        asked.append(float(st.cmd.vdot))
    assert vs[99] > 0.95             # tracking at speed before the braking (t = 1 s)
    a, b = 110, 130                  # 0.2 s within the braking, after the lag's first steps
    made = (vs[a] - vs[b]) / ((b - a) * P / NS)
    return made, -sum(asked[a + 1:b + 1]) / (b - a)


def test_a_lagging_robot_brakes_at_the_deceleration_asked() -> None:
    made, asked = _braking(WINDOW)
    assert asked == pytest.approx(DECEL, rel=0.10), asked   # the law asks the reference's
    assert made == pytest.approx(asked, rel=0.05), (made, asked)


def test_without_the_window_the_lagging_robot_brakes_at_a_fraction() -> None:
    made, asked = _braking(0.0)   # measured speed + one period: the robot lags behind
    assert made < 0.8 * asked, (made, asked)


def test_with_the_window_a_blocked_robot_gets_at_most_the_window_above_its_speed() -> None:
    flat = defaults('smc_controller')
    prm = controller_params_from(flat).with_(dt=0.01)
    loop = ControllerLoop(prm, LoopConfig(dt=0.01, cmd_vel_mode=True, cmd_vel_window=WINDOW))
    loop.on_trajectory(0, 'odom', _braking_line())
    vs, ws = [], []
    for k in range(300):          # blocked from the start: the odometry says v = w = 0
        stamp = T0 + k * P
        loop.on_odometry(stamp, (0.0, 0.0, 0.0, 0.0, 0.0), 'odom', stamp / NS, stamp)
        st = loop.tick(stamp, stamp / NS)
        vs.append(st.v)
        ws.append(st.w)
    lim = prm.limits
    assert max(abs(v) for v in vs) == pytest.approx(lim.vdot_max * WINDOW)   # reached, held
    assert max(abs(w) for w in ws) <= lim.wdot_max * WINDOW + 1e-12
    assert loop.not_following     # the law's change asked, none made
