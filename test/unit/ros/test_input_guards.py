"""
The controller loop against inputs that would wind it up, lock it out or send it sprinting.

In-process on ``ControllerLoop`` with injected stamps and clock (milliseconds
each): a blocked robot and a burst of odometry in cmd_vel mode, a gap in the
odometry (a stalled controller), a far-future stamp, odometry stamped 0, a
frame switch mid-run. The robot is an ideal kinematic unicycle that applies
its cmd_vel over the odometry period (or stands still where it is blocked).
"""

from __future__ import annotations

import math

import pytest
from smc_tracker import interface as cv
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.controller_loop import ActiveTrajectory, ControllerLoop, LoopConfig, Step
from smc_tracker.ros.safety import FollowWatch, stamp_against_clock

NS = 1_000_000_000
P = 10_000_000          # [ns] odometry period (100 Hz)
T0 = 1_700_000_000 * NS  # [ns] a wall-clock epoch stamp


def _loop(**kw: object) -> ControllerLoop:
    flat = defaults('smc_controller')
    cfg = LoopConfig(**{'dt': 0.01, 'cmd_vel_mode': True, **kw})  # type: ignore[arg-type]
    return ControllerLoop(controller_params_from(flat).with_(dt=0.01), cfg)


def _arc(s: list[float], v: float, w: float, tau: float) -> None:
    """Move the unicycle state ``s`` (x, y, theta, v, w) along the arc of (v, w) for tau [s]."""
    x, y, th = s[0], s[1], s[2]
    if abs(w) < 1e-12:
        x, y = x + v * tau * math.cos(th), y + v * tau * math.sin(th)
    else:
        x, y = (x + v / w * (math.sin(th + w * tau) - math.sin(th)),
                y - v / w * (math.cos(th + w * tau) - math.cos(th)))
    s[:] = [x, y, th + w * tau, v, w]


def _step(loop: ControllerLoop, s: list[float], stamp: int, now: int | None = None,
          frame: str = 'odom', blocked: bool = False) -> Step:
    """One odometry message at ``stamp`` (clock ``now``), the step, the robot moved."""
    now = stamp if now is None else now
    loop.on_odometry(stamp, tuple(s), frame, now / NS, now)
    step = loop.tick(now, now / NS)
    if blocked:
        s[3] = s[4] = 0.0
    else:
        _arc(s, step.v, step.w, P / NS)
    return step


def _on_circle() -> tuple[ControllerLoop, list[float], list[int | None]]:
    """Return a loop tracking a 1 m/s circle from its start, the robot on it, the starts."""
    loop = _loop()
    announced: list[int | None] = []

    def announce(a: ActiveTrajectory) -> None:
        announced.append(a.start)

    loop.on_activate = announce
    loop.on_trajectory(0, 'odom', from_reference(Circle(duration=60.0), 60.0, 0.05))
    return loop, [2.0, 0.0, math.pi / 2, 0.0, 0.0], announced


def _cap(loop: ControllerLoop, step: Step) -> float:
    assert step.ref is not None
    return abs(step.ref.v) + loop.cfg.catch_up_margin + 1e-9


def test_a_blocked_robot_does_not_wind_the_command_up_and_is_reported() -> None:
    loop, s, _ = _on_circle()
    lim = loop.prm.limits
    for k in range(100):                       # 1 s of tracking
        _step(loop, s, T0 + k * P)
    blocked = [_step(loop, s, T0 + (100 + k) * P, blocked=True) for k in range(200)]   # 2 s
    # each command is the measured speed (0) plus one period of acceleration: no wind-up
    assert max(abs(st.v) for st in blocked[1:]) <= lim.vdot_max * P / NS + 1e-12
    assert loop.not_following
    warn = [t for lv, t in loop.log if lv == 'warning' and 'not following' in t]
    assert len(warn) == 1, loop.log
    assert all(st.status == cv.STATUS_TRACKING for st in blocked)
    freed = [_step(loop, s, T0 + (300 + k) * P) for k in range(800)]   # freed: 8 s
    assert not loop.not_following
    # the robot, 2 m behind, catches up no faster than the reference plus the margin
    assert all(abs(st.v) <= _cap(loop, st) for st in freed), max(abs(st.v) for st in freed)
    assert max(abs(st.v) for st in freed) > 1.5      # it did catch up, above the reference
    err = [math.hypot(st.cmd.xe, st.cmd.ye) for st in freed[-100:] if st.cmd is not None]
    assert max(err) < 0.05, max(err)


def test_a_burst_of_odometry_does_not_wind_the_command_up() -> None:
    loop, s, _ = _on_circle()
    for k in range(100):
        _step(loop, s, T0 + k * P)
    v0 = s[3]
    lim = loop.prm.limits
    out = []
    for k in range(10_000):   # 10,000 messages 1 us apart: the robot has no time to move
        stamp = T0 + 100 * P + k * 1000
        loop.on_odometry(stamp, tuple(s), 'odom', stamp / NS, stamp)
        out.append(loop.tick(stamp, stamp / NS))
    # each at most one period of the acceleration limit from the measured speed (the
    # median period falls from 10 ms to its floor, 1 ms, within the first messages)
    assert max(abs(st.v - v0) for st in out) <= lim.vdot_max * 0.01 + 1e-12
    assert loop.period() == 0.001
    assert max(abs(st.v - v0) for st in out[100:]) <= lim.vdot_max * 0.001 + 1e-12


def test_after_a_gap_the_trajectory_is_retimed_and_announced_without_a_sprint() -> None:
    loop, s, announced = _on_circle()
    for k in range(200):                      # 2 s of tracking
        last = _step(loop, s, T0 + k * P)
    assert last.ref is not None and len(announced) == 1
    t_last = last.ref.t
    # the controller stalled for 2 s; then the odometry queued before the stall comes first:
    stalled = T0 + 199 * P
    now = T0 + 400 * P
    assert not loop.on_odometry(stalled, tuple(s), 'odom', now / NS, now)
    assert loop.tick(now, now / NS).cmd is None     # never a command from stale odometry
    # then fresh odometry (the robot stood where it was)
    after = [_step(loop, s, T0 + (400 + k) * P) for k in range(600)]
    first = after[0]
    assert first.cmd is not None and first.ref is not None
    # re-timed: the reference goes on from where it was (one period on), not 2 s ahead
    assert first.ref.t == pytest.approx(t_last + P / NS, abs=1e-9)
    assert announced == [T0, T0 + 200 * P]   # moved by the gap less one period
    assert any('re-timed by 2.000 s' in t for _lv, t in loop.log), loop.log
    assert all(abs(st.v) <= _cap(loop, st) for st in after)
    err = [math.hypot(st.cmd.xe, st.cmd.ye) for st in after if st.cmd is not None]
    assert max(err) < 0.05, max(err)


def test_after_a_gap_torque_commands_ask_no_more_than_the_catch_up_bound() -> None:
    loop = _loop(cmd_vel_mode=False)
    loop.on_trajectory(0, 'odom', from_reference(Circle(duration=60.0), 60.0, 0.05))
    s = [2.0, 0.0, math.pi / 2, 1.0, 0.5]
    for k in range(50):
        _step(loop, s, T0 + k * P)
    # odometry lost for 3 s while the robot was pushed 1 m back along its heading, at rest
    s[1] -= 1.0
    s[3] = s[4] = 0.0
    bound = []
    for k in range(300):
        stamp = T0 + (350 + k) * P
        loop.on_odometry(stamp, tuple(s), 'odom', stamp / NS, stamp)
        st = loop.tick(stamp, stamp / NS)
        assert st.cmd is not None
        v_next = s[3] + st.cmd.vdot * P / NS    # the speed the command reaches in a period
        bound.append((abs(v_next), _cap(loop, st)))
        _arc(s, v_next, s[4] + st.cmd.wdot * P / NS, P / NS)
    assert all(v <= cap for v, cap in bound), max(v - cap for v, cap in bound)
    assert max(v for v, _ in bound) > 1.5   # it catches up, bounded


def test_a_gap_shorter_than_the_odometry_timeout_is_not_retimed_but_bounded() -> None:
    loop = _loop(cmd_vel_mode=False)   # torque mode: no follow watch, the gap alone
    announced: list[int | None] = []
    loop.on_activate = lambda a: announced.append(a.start)   # type: ignore[func-returns-value]
    loop.on_trajectory(0, 'odom', from_reference(Circle(duration=60.0), 60.0, 0.05))
    s = [2.0, 0.0, math.pi / 2, 1.0, 0.5]

    def step(stamp: int) -> tuple[Step, float]:
        loop.on_odometry(stamp, tuple(s), 'odom', stamp / NS, stamp)
        st = loop.tick(stamp, stamp / NS)
        assert st.cmd is not None
        v_next = s[3] + st.cmd.vdot * P / NS     # the speed the command reaches in a period
        _arc(s, v_next, s[4] + st.cmd.wdot * P / NS, P / NS)
        return st, v_next

    for k in range(100):
        step(T0 + k * P)
    assert not loop.catching_up
    # a 0.4 s freeze (under odom_timeout, 0.5 s): the robot stopped, pushed 1 m back meanwhile
    s[0], s[1] = s[0] - math.cos(s[2]), s[1] - math.sin(s[2])
    s[3] = s[4] = 0.0
    after = [step(T0 + (140 + k) * P) for k in range(400)]
    assert announced == [T0] and after[0][0].ref is not None
    assert after[0][0].ref.t == pytest.approx(1.40, abs=1e-9)   # not re-timed: it went on
    assert all(abs(v) <= _cap(loop, st) for st, v in after), max(abs(v) for _, v in after)
    assert max(abs(v) for _, v in after) > 1.5   # it catches up, bounded
    assert not loop.catching_up   # caught up within 0.1 m: the bound is off again


def test_a_far_future_stamp_is_rejected_and_does_not_latch_the_guard() -> None:
    loop, s, _ = _on_circle()
    for k in range(10):
        _step(loop, s, T0 + k * P)
    now = T0 + 10 * P
    future = (2 ** 31 - 1) * NS               # 2038: the largest int32 seconds
    assert not loop.on_odometry(future, tuple(s), 'odom', now / NS, now)
    assert loop.tick(now, now / NS).status == cv.STATUS_INPUT_REJECTED
    assert loop.odom_guard.last == T0 + 9 * P          # not latched
    later = [_step(loop, s, T0 + (11 + k) * P) for k in range(100)]
    assert all(st.status == cv.STATUS_TRACKING and st.cmd is not None for st in later)
    assert loop.rejected == 1
    warn = [t for lv, t in loop.log if lv == 'warning' and 'rejected' in t]
    assert len(warn) == 1 and 'ahead of the clock' in warn[0]


def test_odometry_stamped_zero_is_rejected_not_tracked() -> None:
    loop, s, _ = _on_circle()
    steps = []
    for k in range(300):
        now = T0 + k * P
        loop.on_odometry(0, tuple(s), 'odom', now / NS, now)
        steps.append(loop.tick(now, now / NS))
    assert all(st.cmd is None and st.status == cv.STATUS_INPUT_REJECTED for st in steps)
    warn = [t for lv, t in loop.log if lv == 'warning' and 'rejected' in t]
    assert len(warn) == 1 and 'never set' in warn[0], loop.log
    assert loop.rejected == 300
    # on a simulated clock at 0 a stamp 0 is the first step, tracked
    sim, s2, _ = _on_circle()
    assert _step(sim, s2, 0, now=0).cmd is not None


def test_odometry_switching_frame_mid_run_is_rejected_then_tracking_resumes() -> None:
    loop, s, _ = _on_circle()
    for k in range(50):
        _step(loop, s, T0 + k * P)
    shifted = [s[0] + 2.0, s[1], s[2], s[3], s[4]]   # the map frame: 2 m off
    bad = []
    for k in range(50):
        stamp = T0 + (50 + k) * P
        assert not loop.on_odometry(stamp, tuple(shifted), 'map', stamp / NS, stamp)
        bad.append(loop.tick(stamp, stamp / NS))
    assert all(st.cmd is None and st.status == cv.STATUS_INPUT_REJECTED for st in bad)
    warn = [t for lv, t in loop.log if lv == 'warning' and 'rejected' in t]
    assert len(warn) == 1 and "frame_id 'map' is not the odometry frame 'odom'" in warn[0]
    s[3] = s[4] = 0.0      # the robot stopped meanwhile
    again = [_step(loop, s, T0 + (100 + k) * P) for k in range(300)]
    assert all(st.cmd is not None and st.status == cv.STATUS_TRACKING for st in again)
    assert all(abs(st.v) <= _cap(loop, st) for st in again)


def test_stamp_against_clock_names_the_side_and_the_bound() -> None:
    tol = NS
    assert stamp_against_clock(T0, T0, tol) == ''
    assert stamp_against_clock(T0 + tol, T0, tol) == ''
    assert stamp_against_clock(T0 - tol, T0, tol) == ''
    assert 'ahead of the clock' in stamp_against_clock(T0 + tol + 1, T0, tol)
    why = stamp_against_clock(T0 - tol - 1, T0, tol)
    assert 'behind the clock' in why and 'never set' not in why
    assert 'never set' in stamp_against_clock(0, T0, tol)


def test_lockstep_judges_a_stamp_against_the_previous_one() -> None:
    loop = _loop(lockstep=True, cmd_vel_mode=False)
    loop.on_trajectory(0, 'odom', from_reference(Circle(), 10.0, 0.05))
    state = (2.0, 0.0, math.pi / 2, 0.0, 0.0)
    # the node clock is not the lockstep clock: it is not consulted
    assert loop.on_odometry(0, state, 'odom', 0.0, T0)
    assert not loop.on_odometry((2 ** 31 - 1) * NS, state, 'odom', 0.0, T0)
    assert loop.on_odometry(P, state, 'odom', 0.0, T0)
    assert [st.ref.t for st in loop.lockstep_steps(0.0) if st.ref] == [0.0, 0.01]


def test_follow_watch_tells_a_late_robot_from_a_blocked_one() -> None:
    def run(latency: int, blocked_from: int, n: int = 200) -> list[bool]:
        watch = FollowWatch(0.5)
        v, cmds, out = 0.0, [0.0] * (latency + 1), []
        for k in range(n):
            stamp = k * P
            change = watch.update(stamp, v)
            out.append(watch.not_following)
            assert change is None or change == watch.not_following
            cmd = v + 10.0 * P / NS           # 10 m/s^2 asked, from the measured speed
            watch.asked(stamp, v, cmd - v)
            cmds.append(cmd)
            v = 0.0 if k >= blocked_from else cmds[-1 - latency]   # applied `latency` late
        return out

    for latency in (0, 1, 2, 4, 6):             # up to 60 ms late: following
        assert not any(run(latency, 10 ** 9)), latency
    blocked = run(1, 100)
    assert not any(blocked[:100]) and all(blocked[135:])   # flagged within the 0.3 s window
    # a burst: the window holds at most max_entries steps, the sum stays exact
    watch = FollowWatch(0.5, max_entries=100)
    for k in range(10_000):
        watch.asked(k * 1000, 1.0, 0.001)
    assert len(watch.steps) == 100 and watch.asked_sum == pytest.approx(0.1)
