"""
The controller's logic without rclpy (ros/controller_loop.py) and the trajectory it samples.

Milliseconds each: trajectory sampling against the package's references,
start on the first step, scheduled start, replacement without a command jump,
interpolation of streamed points by stamp, the measured odometry period, bad
trajectories refused with a reason and no motion, the hold at the end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from smc_tracker import interface as cv
from smc_tracker.core.path_timing import PlanLimits, time_plan
from smc_tracker.core.references import Circle, condition2, FigureEight, Reference, Waypoints
from smc_tracker.core.trajectory import from_reference, SampledTrajectory
from smc_tracker.errors import TrajectoryError
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig

NS = 1_000_000_000


def _loop(**kw: object) -> ControllerLoop:
    flat = defaults('smc_controller')
    cfg = LoopConfig(**{'dt': 0.01, **kw})  # type: ignore[arg-type]
    return ControllerLoop(controller_params_from(flat).with_(dt=0.01), cfg)


def _arc(x: float, y: float, th: float, v: float, w: float, tau: float) -> tuple[float, ...]:
    if abs(w) < 1e-12:
        return x + v * tau * math.cos(th), y + v * tau * math.sin(th), th
    return (x + v / w * (math.sin(th + w * tau) - math.sin(th)),
            y - v / w * (math.cos(th + w * tau) - math.cos(th)), th + w * tau)


@pytest.mark.parametrize('name', ['condition2', 'circle', 'figure8', 'waypoints'])
def test_sampled_trajectory_reproduces_the_package_references(name: str) -> None:
    wp = Waypoints((0.0, 1.0, 2.0, 3.0, 5.0, 6.0), (0.0, 1.0, 2.0, 2.0, 3.0, 5.0),
                   (0.0, 0.5, 1.0, 2.0, 2.0, 1.0))
    traj, dur, tol = {'condition2': (condition2(), 17.0, 1e-12),
                      'circle': (Circle(speed=3.0), 20.0, 1e-12),
                      'figure8': (FigureEight(), 20.0, 1e-10),
                      'waypoints': (wp, 6.0, 1e-12)}[name]
    st = from_reference(traj, dur, 0.05)
    worst = 0.0
    for t in np.arange(0.0, dur + 1.0, 0.00731):
        a, b = traj.sample(float(t)), st.sample(float(t))
        worst = max(worst, math.hypot(a.x - b.x, a.y - b.y),
                    abs(math.remainder(a.theta - b.theta, 2 * math.pi)))
    assert worst < tol, worst
    # the velocity steps of condition 2 are exact arcs, not smoothed
    if name == 'condition2':
        assert set(st.kinds) == {'arc'}


def test_plans_with_too_few_poses_are_named() -> None:
    with pytest.raises(TrajectoryError, match='1 pose'):
        time_plan([(0.0, 0.0, 0.0)], PlanLimits())
    with pytest.raises(TrajectoryError, match='fewer than 2 distinct'):
        time_plan([(1.0, 1.0, 0.0), (1.0, 1.0, 0.0)], PlanLimits())


def _drive(loop: ControllerLoop, state: list[float], t0: int, n: int, period: int,
           unicycle: bool = True) -> list:
    """Step the loop on an ideal kinematic unicycle that applies its cmd_vel."""
    steps = []
    for k in range(n):
        stamp = t0 + k * period
        loop.on_odometry(stamp, tuple(state), 'odom', stamp / NS)
        step = loop.tick(stamp, stamp / NS)
        steps.append(step)
        if unicycle:
            state[3], state[4] = step.v, step.w
            state[0], state[1], state[2] = _arc(state[0], state[1], state[2], step.v, step.w,
                                                period / NS)
    return steps


def test_tracking_starts_on_the_first_step_with_the_trajectory() -> None:
    loop = _loop(cmd_vel_mode=True)
    state = [2.3, 0.0, math.pi / 2, 0.0, 0.0]   # 0.3 m off the circle's start
    pre = _drive(loop, state, 5 * NS, 3, 20_000_000)
    assert all(s.cmd is None and s.status == cv.STATUS_WAITING for s in pre)
    loop.on_trajectory(0, 'odom', from_reference(Circle(), 10.0, 0.05))
    steps = _drive(loop, state, 6 * NS, 5, 20_000_000)
    first = steps[0]
    assert first.cmd is not None and first.ref is not None and first.ref.t == 0.0
    assert math.hypot(first.cmd.xe, first.cmd.ye) == pytest.approx(0.3, abs=1e-12)
    assert [round(s.ref.t, 9) for s in steps] == [0.0, 0.02, 0.04, 0.06, 0.08]
    assert any(level == 'info' and 'tracking the trajectory from 6.000 s' in text
               for level, text in loop.log)


def test_scheduled_start_and_replacement_without_a_command_jump() -> None:
    loop = _loop(cmd_vel_mode=True)
    state = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
    loop.on_trajectory(3 * NS, 'odom', from_reference(Circle(), 30.0, 0.05))
    before = _drive(loop, state, 2 * NS, 10, 20_000_000)   # 2.0 .. 2.18 s
    assert all(s.cmd is None for s in before)
    steps = _drive(loop, state, 3 * NS, 300, 20_000_000)   # 6 s on the circle
    assert steps[0].ref.t == 0.0
    # a new trajectory (a circle of 2.5 m) replaces it from the next step
    loop.on_trajectory(0, 'odom', from_reference(Circle(radius=2.5), 30.0, 0.05))
    after = _drive(loop, state, 9 * NS, 200, 20_000_000)
    assert after[0].ref.t == 0.0 and after[0].ref.x == pytest.approx(2.5)
    prm = loop.prm
    vs = [s.v for s in steps[-5:] + after]
    dv = np.abs(np.diff(vs))
    # the commands move no faster than the acceleration limit over one period
    assert dv.max() <= prm.limits.vdot_max * 0.02 + 1e-9
    err = [math.hypot(s.cmd.xe, s.cmd.ye) for s in after[-20:]]
    assert max(err) < 0.05, max(err)


def test_points_are_interpolated_by_stamp_not_latest() -> None:
    loop = _loop(reference_input='points')
    circ = Circle()
    for k in range(5):   # points every 10 ms, stamps 1.00 .. 1.04 s
        loop.on_reference_point(NS + k * 10_000_000, circ.sample(k * 0.01), 1.0)
    r = loop.reference_at(NS + 15_000_000)
    exact = circ.sample(0.015)
    assert (r.x, r.y) == pytest.approx((exact.x, exact.y), abs=1e-12)
    latest = circ.sample(0.04)
    assert abs(r.x - latest.x) + abs(r.y - latest.y) > 1e-3


def test_measured_period_integrates_cmd_vel() -> None:
    loop = _loop(cmd_vel_mode=True)
    loop.on_trajectory(0, 'odom', from_reference(Circle(), 10.0, 0.05))
    state = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
    steps = _drive(loop, state, NS, 10, 20_000_000)
    assert loop.period() == pytest.approx(0.02)
    s = steps[-1]
    prev = steps[-2]
    assert s.v == pytest.approx(prev.v + s.cmd.vdot * 0.02, abs=1e-12)
    fixed = _loop(cmd_vel_mode=True, measured_period=False)
    assert fixed.period() == 0.01


def test_bad_frame_and_bad_trajectory_mean_no_motion() -> None:
    loop = _loop(cmd_vel_mode=True)
    state = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
    _drive(loop, state, NS, 2, 20_000_000)
    loop.on_trajectory(0, 'map', from_reference(Circle(), 10.0, 0.05))
    loop.trajectory_error('trajectory', 'trajectory is empty: no points')
    steps = _drive(loop, state, 2 * NS, 10, 20_000_000)
    assert all(s.cmd is None and s.v == 0.0 and s.w == 0.0 for s in steps)
    errors = [text for level, text in loop.log if level == 'error']
    assert any("frame_id 'map' is not the odometry frame 'odom'" in e for e in errors)
    assert any('empty' in e and 'no motion' in e for e in errors)


def test_a_trajectory_before_any_odometry_has_its_frame_checked_at_the_first() -> None:
    loop = _loop(cmd_vel_mode=True)
    loop.on_trajectory(0, 'map', from_reference(Circle(), 10.0, 0.05))
    loop.on_trajectory(0, 'odom', from_reference(Circle(), 10.0, 0.05))
    assert not [t for lv, t in loop.log if lv == 'error']
    state = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
    steps = _drive(loop, state, NS, 5, 20_000_000)
    errors = [text for level, text in loop.log if level == 'error']
    assert len(errors) == 1 and "frame_id 'map' is not the odometry frame 'odom'" in errors[0]
    assert loop.rejected == 1 and [a.frame for a in loop.trajs] == ['odom']
    assert steps[-1].cmd is not None   # the trajectory in the odometry frame is tracked


def test_lockstep_snaps_the_trajectory_time_to_k_dt() -> None:
    loop = _loop(lockstep=True)
    loop.on_trajectory(0, 'odom', from_reference(condition2(), 17.0, 0.05))
    for k in range(3):
        stamp = cv.sec_to_ns(k * 0.01)
        loop.on_odometry(stamp, (0.0, 0.0, 0.0, 0.0, 0.0), 'odom', 0.0)
    steps = loop.lockstep_steps(0.0)
    assert [s.ref.t for s in steps] == [0.0, 0.01, 0.02]
    assert loop.answered(cv.sec_to_ns(0.02)) and not loop.answered(cv.sec_to_ns(0.03))


def test_end_of_trajectory_is_held_with_zero_velocity() -> None:
    """Held: the hold law's velocities v = hold_k_x x_e, w = hold_k_theta theta_e (to 0)."""
    loop = _loop(cmd_vel_mode=True)
    loop.on_trajectory(0, 'odom', from_reference(Circle(duration=4.0), 4.0, 0.05))
    state = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
    steps = _drive(loop, state, NS, 700, 20_000_000)   # 4 s of circle, 10 s after
    end = Circle(duration=4.0).sample(4.0)
    late = steps[-250:]   # the last 5 s
    assert all(s.status == cv.STATUS_TRACKING for s in late)   # the end is not "stale"
    assert math.hypot(state[0] - end.x, state[1] - end.y) < 0.02
    held = [s.held for s in late]
    assert sum(held) > 0.9 * len(held), sum(held)
    prm = loop.prm
    for s in late:
        if s.held:
            assert s.v == prm.hold_k_x * s.cmd.xe and s.w == prm.hold_k_theta * s.cmd.the
    assert np.mean([abs(s.v) for s in late]) < 0.01
    # the velocity loop pulls the pose in: not left where it entered the band (hold_radius)
    assert math.hypot(state[0] - end.x, state[1] - end.y) < 0.05 * prm.hold_radius


def test_plan_is_timed_within_its_limits_and_ends_at_rest() -> None:
    poses = [(0.2 * i, 0.0, 0.0) for i in range(10)]
    poses += [(1.8, 0.2 * i, math.pi / 2) for i in range(1, 8)]
    poses += [(1.8 + 0.2 * i, 1.4 + 0.5 * math.sin(2 * math.pi * i / 13), math.nan)
              for i in range(1, 14)]
    assert len(poses) == 30
    lim = PlanLimits(v_max=1.0, a_max=1.0, lateral_a_max=1.0, w_max=2.0)
    st = time_plan(poses, lim)
    pts = st.points
    assert max(abs(p.v) for p in pts) <= lim.v_max + 1e-9
    assert max(abs(p.v * p.w) for p in pts) <= lim.lateral_a_max + 1e-6
    assert max(abs(p.w) for p in pts) <= lim.w_max + 1e-6
    assert pts[0].v == 0.0 and pts[-1].v == 0.0
    assert (pts[-1].x, pts[-1].y) == pytest.approx((poses[-1][0], poses[-1][1]), abs=1e-9)
    # a pose facing against the travel is driven backwards
    rev = time_plan([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (2.0, 0.0, 0.0), (1.5, 0.3, 0.0),
                     (1.0, 0.6, 0.0)], lim)
    assert min(p.v for p in rev.points) < -0.5 and max(p.v for p in rev.points) > 0.5
    # from the robot's speed and position: the robot 0.5 m before the first pose at 0.8 m/s
    joined = time_plan(poses, lim, (-0.5, 0.0, 0.0, 0.8, 0.0))
    assert joined.points[0].x == -0.5 and joined.points[0].v == pytest.approx(0.8)


def test_sampled_trajectory_validation() -> None:
    with pytest.raises(TrajectoryError, match='empty'):
        SampledTrajectory.from_points([])
    r = Reference(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(TrajectoryError, match=r'points\[1\].time_from_start'):
        SampledTrajectory.from_points([r, r])
    with pytest.raises(TrajectoryError, match=r'points\[0\].v = nan'):
        SampledTrajectory.from_points([r._replace(v=math.nan)])


def test_points_input_holds_the_last_point_after_reference_finished() -> None:
    loop = _loop(reference_input='points', cmd_vel_mode=True, reference_timeout=0.5)
    circ = Circle()
    for k in range(3):
        loop.on_reference_point(NS + k * 10_000_000, circ.sample(k * 0.01), 1.0)
    loop.on_odometry(2 * NS, (2.0, 0.0, math.pi / 2, 0.0, 0.0), 'odom', 3.0)
    # the stream stopped 2 s ago: stale, a stop
    assert loop.tick(2 * NS, 3.0).status == cv.STATUS_REFERENCE_STALE
    loop.on_finished(True)
    loop.on_odometry(3 * NS, (2.0, 0.0, math.pi / 2, 0.0, 0.0), 'odom', 3.0)
    step = loop.tick(3 * NS, 3.0)
    last = circ.sample(0.02)
    assert step.status == cv.STATUS_TRACKING
    assert (step.ref.x, step.ref.y, step.ref.v) == (last.x, last.y, 0.0)


def test_clock_reset_restarts_the_trajectory_it_does_not_forget_it() -> None:
    loop = _loop(cmd_vel_mode=True)
    loop.on_trajectory(0, 'odom', from_reference(Circle(), 10.0, 0.05))
    state = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
    steps = _drive(loop, state, 5 * NS, 10, 20_000_000)
    assert steps[0].ref.t == 0.0
    reset = loop.tick(NS, 6.0)   # the clock went back to 1 s (a sim restart)
    assert reset.status == cv.STATUS_CLOCK_RESET
    again = _drive(loop, [2.0, 0.0, math.pi / 2, 0.0, 0.0], NS, 5, 20_000_000)
    assert again[0].cmd is not None and again[0].ref.t == 0.0


def test_params_for_a_measured_period_equal_the_validated_ones() -> None:
    loop = _loop()
    assert loop._params_for(loop.prm.dt) is loop.prm
    for period in (0.0103, 0.0097, 0.05):
        fast = loop._params_for(period)
        assert fast == loop.prm.with_(dt=period) and fast.dt == period
    assert loop.prm.dt == 0.01   # the loop's own params are not touched


def test_slow_odometry_is_warned_once_per_slow_spell_and_never_in_lockstep() -> None:
    def spell(loop: ControllerLoop, t: int, period: int, n: int) -> int:
        for _ in range(n):
            assert loop.on_odometry(t, (0.0, 0.0, 0.0, 0.0, 0.0), 'odom', t / NS)
            t += period
        return t

    def warned(loop: ControllerLoop) -> int:
        return sum('odometry period' in text for _level, text in loop.log)

    loop = _loop()
    t = spell(loop, 0, 10_000_000, 20)                     # 100 Hz against dt 0.01 s
    assert warned(loop) == 0
    t = spell(loop, t, 20_000_000, 20)                     # 2 dt exactly: not beyond it
    assert warned(loop) == 0
    t = spell(loop, t, 200_000_000, 30)                    # 5 Hz: one warning
    assert warned(loop) == 1
    assert 'odometry period 0.2 s (median of the last 8) is more than 2 x dt' in loop.log[-1][1]
    t = spell(loop, t, 10_000_000, 20)                     # back, then slow again: one more
    spell(loop, t, 200_000_000, 30)
    assert warned(loop) == 2
    lockstep = _loop(lockstep=True)
    spell(lockstep, 0, 200_000_000, 30)
    assert warned(lockstep) == 0
