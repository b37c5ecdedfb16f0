"""
The simulated robot's logic without rclpy (ros/robot_loop.py), in milliseconds.

Hand-computed cases: one torque step is core.model.step of (7)'s
accelerations less the disturbance of simulate's table; a command older
than the timeout brakes to rest within the limits, without disturbance; the
brake flag, non-finite and absurd commands; the velocity tracker; lockstep
steps only on the answer to the last odometry (stamps, resends, the end);
and a lockstep drive with the control law equals simulate(backend='scalar').
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from smc_tracker.core.controllers import (advance_memory, control, ControllerParams,
                                          initial_memory)
from smc_tracker.core.disturbance import DisturbanceParams, DisturbanceSequence
from smc_tracker.core.model import accel_from_torque, RobotParams, step, yaw_roundtrip
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.references import condition2
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.interface import sec_to_ns
from smc_tracker.params import defaults, load_config
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig
from smc_tracker.ros.reference_loop import ReferenceScheduler, SchedulerConfig
from smc_tracker.ros.robot_loop import (ABSURD, OdomOut, robot_loop_from_flat, RobotConfig,
                                        RobotLoop)

NS = 1_000_000_000
DT = 0.01
QUIET = DisturbanceParams(enabled=False)
RUN = 1.0  # [s] of the offline lockstep runs
CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'smc_tracker.yaml'


def _loop(dist: DisturbanceParams = QUIET, x0: tuple[float, ...] = (0.0,) * 5,
          **kw: object) -> RobotLoop:
    cfg = RobotConfig(**{'dt': DT, **kw})  # type: ignore[arg-type]
    return RobotLoop(RobotParams(), dist, cfg, x0)


def test_from_flat_takes_the_node_defaults() -> None:
    f = defaults('sim_robot')
    loop = robot_loop_from_flat(f)
    assert loop.cfg == RobotConfig.from_flat(f)
    assert loop.cfg.dt == f['dt'] and loop.cfg.command_timeout == f['command_timeout']
    assert not loop.cfg.velocity_mode and not loop.cfg.lockstep and not loop.cfg.sim_clock
    assert loop.x == (f['initial.x'], f['initial.y'], f['initial.theta'], 0.0, 0.0)
    f = {**f, 'input_mode': 'velocity', 'publish_clock': True, 'initial.x': 2.5}
    loop = robot_loop_from_flat(f)
    assert loop.cfg.velocity_mode and loop.cfg.sim_clock and loop.x[0] == 2.5
    assert RobotConfig.from_flat({**f, 'publish_clock': False, 'lockstep': True}).sim_clock


def test_constant_torque_step_by_hand() -> None:
    """tau_R = tau_L = 1 N m: vdot = 2 / (m r) = 4 m/s^2; after dt v = a dt, x = a dt^2 / 2."""
    loop = _loop(command_timeout=0.0)
    assert loop.start(0, 0.0) == OdomOut(0, (0.0,) * 5)
    assert loop.on_command((1.0, 1.0), None, 0, 0.0) is None   # free-running: in force
    out = loop.step(10_000_000, 0.01)
    assert out is not None and out.stamp == 10_000_000   # no sim clock: the node's clock
    x, y, th, v, w = out.state
    assert v == pytest.approx(0.04, abs=1e-15) and x == pytest.approx(2e-4, abs=1e-15)
    assert y == th == w == 0.0
    assert loop.k == 1 and loop.sim_time() == DT and loop.state_text() == 'running'


def test_torque_step_equals_core_step_with_the_disturbance_of_simulate() -> None:
    dist = DisturbanceParams(variance=0.5, period=0.03, seed=7)
    loop = _loop(dist, (1.0, -2.0, 0.3, 0.5, -0.1), sim_clock=True, command_timeout=0.0)
    loop.start(0, 0.0)
    tau = (0.8, -0.3)
    loop.on_command(tau, None, 0, 0.0)
    # simulate's disturbance table: the same seeded sequence, indexed by floor(t / period)
    spec = RunSpec(ControllerParams(dt=DT), (5.0, 3.0, math.pi / 4), disturbance=dist)
    table = simulate(condition2(), [spec], 0.1, DT).disturbance[0]
    assert abs(table[0, 0]) > 0.0 and table[0, 0] != table[3, 0]   # on, and it changes
    x = loop.x
    for k in range(10):
        out = loop.step(0, k * 0.01)   # the sim clock: stamps k dt whatever the node clock
        vdot, wdot = accel_from_torque(*tau, RobotParams())
        x = step(x, (vdot - table[k, 0], wdot - table[k, 1]), DT)
        assert out is not None and out.stamp == sec_to_ns((k + 1) * DT)
        assert out.state == x   # bit-identical


def test_a_command_older_than_the_timeout_brakes_to_rest_without_disturbance() -> None:
    dist = DisturbanceParams(variance=1.0, seed=3)
    loop = _loop(dist, (0.0, 0.0, 0.0, 1.0, 0.5), command_timeout=0.5,
                 vdot_max=2.0, wdot_max=40.0)
    loop.start(0, 0.0)
    loop.on_command((1.0, 1.0), None, 0, 0.0)
    assert not loop.stale(sec_to_ns(0.5))          # exactly the timeout: still in force
    assert loop.stale(sec_to_ns(0.5) + 1)          # one ns older: a stop
    x0 = loop.x
    out = loop.step(sec_to_ns(0.6), 0.6)
    assert loop.log == [('warning', 'command timeout: braking to rest')]
    # the stop: (0 - v) / dt clipped to the limits, no disturbance
    assert out is not None
    assert out.state == step(x0, (-2.0, -40.0), DT)   # (-1 / dt, -0.5 / dt) clipped
    assert loop.state_text() == 'braking'
    loop.log.clear()
    for _ in range(200):
        last = loop.step(sec_to_ns(0.7), 0.7)
    assert last is not None and last.state[3] == 0.0 and last.state[4] == 0.0   # at rest
    assert loop.log == []                           # said once
    # a new command ends the stop
    loop.on_command((1.0, 1.0), None, sec_to_ns(0.7), 0.7)
    assert not loop.stale(sec_to_ns(0.7)) and loop.accel(sec_to_ns(0.7))[0] == 4.0


def test_no_timeout_without_a_limit_and_no_motion_before_a_command() -> None:
    loop = _loop(command_timeout=0.0)
    loop.start(0, 0.0)
    assert loop.stale(0) and loop.state_text() == 'waiting for commands'
    out = loop.step(NS, 1.0)
    assert out is not None and out.state == (0.0,) * 5 and loop.log == []   # not a timeout
    loop.on_command((0.5, 0.5), None, 0, 0.0)
    assert not loop.stale(10**6 * NS)


def test_brake_flag_stops_at_once_and_is_said_once() -> None:
    loop = _loop(x0=(0.0, 0.0, 0.0, 0.1, 0.0), vdot_max=100.0)
    loop.start(0, 0.0)
    loop.on_command((5.0, 5.0), None, 0, 0.0, brake=True)
    loop.on_command((5.0, 5.0), None, 0, 0.0, brake=True)
    assert loop.log == [('warning', 'brake command: braking to rest')]
    vdot, wdot, stopped = loop.accel(0)
    assert stopped and vdot == pytest.approx(-0.1 / DT) and wdot == 0.0
    assert loop.step(0, 0.0).state[3] == pytest.approx(0.0, abs=1e-15)   # type: ignore[union-attr]
    assert loop.state_text() == 'braking'


@pytest.mark.parametrize('cmd', [(math.nan, 0.0), (0.0, math.inf), (ABSURD * 1.01, 0.0),
                                 (0.0, -2 * ABSURD)])
def test_non_finite_and_absurd_commands_are_ignored_and_the_warning_throttled(
        cmd: tuple[float, float]) -> None:
    loop = _loop()
    loop.start(0, 0.0)
    for wall in (0.0, 0.5, 0.99):
        assert loop.on_command(cmd, None, 0, wall) is None
    assert loop.cmd is None and loop.last_cmd_wall is None
    assert len(loop.log) == 1 and loop.log[0][0] == 'warning'
    assert ('absurd' if math.isfinite(sum(cmd)) else 'non-finite') in loop.log[0][1]
    loop.on_command(cmd, None, 0, 1.0)     # a second later: said again
    assert len(loop.log) == 2
    loop.on_command((ABSURD, -ABSURD), None, 0, 1.0)   # the bound itself is taken
    assert loop.cmd == (ABSURD, -ABSURD)


def test_velocity_mode_tracks_the_command_within_the_limits() -> None:
    loop = _loop(velocity_mode=True, time_constant=0.05, vdot_max=3.0, wdot_max=1.0)
    loop.start(0, 0.0)
    loop.on_command((1.0, 0.2), None, 0, 0.0)
    # (1 - 0) / 0.05 = 20 -> 3; (0.2 - 0) / 0.05 = 4 -> 1
    assert loop.accel(0) == (3.0, 1.0, False)
    loop.on_command((0.01, 0.001), None, 0, 0.0)
    assert loop.accel(0) == pytest.approx((0.2, 0.02, False))   # inside the limits
    loop = _loop(velocity_mode=True, time_constant=0.0)
    loop.start(0, 0.0)
    loop.on_command((0.05, 0.0), None, 0, 0.0)
    out = loop.step(0, 0.0)   # tc = 0: at most dt, the command reached in one step
    assert out is not None and out.state[3] == pytest.approx(0.05, abs=1e-15)


def test_lockstep_steps_only_on_the_answer_to_the_last_odometry() -> None:
    loop = _loop(lockstep=True, sim_clock=True, max_duration=0.03)
    assert loop.state_text() == 'waiting for subscribers'
    assert loop.on_command((1.0, 1.0), None, 0, 0.0) is None   # before the start: no step
    assert loop.start(123, 0.0) == OdomOut(0, (0.0,) * 5) and loop.awaiting
    assert loop.step(5 * NS, 0.0) is None and loop.k == 0   # no free-running step
    assert loop.on_command((1.0, 1.0), 5_000_000, 0, 0.0) is None   # answers another stamp
    assert loop.k == 0
    out = loop.on_command((1.0, 1.0), 0, 777, 0.1)                  # the answer to odom 0
    assert out is not None and out.stamp == 10_000_000 and loop.k == 1 and loop.awaiting
    assert out.state == step((0.0,) * 5, accel_from_torque(1.0, 1.0, RobotParams()), DT)
    # a second answer to odom 0 (the controller answered a resend) is not a step
    assert loop.on_command((1.0, 1.0), 0, 0, 0.1) is None and loop.k == 1
    # an unstamped command (cmd_vel Twist) answers whatever odometry is out
    out = loop.on_command((0.0, 0.0), None, 0, 0.2)
    assert out is not None and out.stamp == 20_000_000 and loop.awaiting
    out = loop.on_command((0.0, 0.0), 20_000_000, 0, 0.3)
    assert out is not None and out.stamp == 30_000_000
    assert not loop.awaiting and loop.finished and loop.state_text() == 'finished'
    assert loop.log == [('info', 'max_duration 0.03 s reached after 3 steps')]
    assert loop.on_command((0.0, 0.0), 30_000_000, 0, 0.4) is None and loop.k == 3


def test_lockstep_never_times_out_and_resends_an_unanswered_odometry() -> None:
    loop = _loop(lockstep=True, sim_clock=True, command_timeout=0.5, lockstep_resend=1.0)
    assert loop.resend(0, 100.0) is None          # not started
    loop.start(0, 10.0)
    assert loop.resend(0, 11.0) is None           # not yet (1 s, not more)
    again = loop.resend(0, 11.5)
    assert again == OdomOut(0, (0.0,) * 5)
    assert loop.log == [('warning', 'lockstep: no command for t=0.000 s after 1.0 s; '
                                    'resending the odometry')]
    assert loop.resend(0, 12.0) is None           # counted from the resend
    out = loop.on_command((1.0, 1.0), 0, 0, 1000.0)   # an answer an hour later: no stop
    assert out is not None and out.state[3] > 0.0
    assert not loop.stale(10**6 * NS)
    no_resend = _loop(lockstep=True, sim_clock=True, lockstep_resend=0.0)
    no_resend.start(0, 0.0)
    assert no_resend.resend(0, 1e6) is None


def test_lockstep_non_finite_state_ends_the_run() -> None:
    loop = _loop(x0=(0.0, 0.0, 0.0, math.inf, 0.0), lockstep=True, sim_clock=True)
    loop.start(0, 0.0)
    assert loop.on_command((0.0, 0.0), 0, 0, 0.0) is None
    assert loop.finished and loop.log[-1][0] == 'error' and 'not finite' in loop.log[-1][1]


def test_free_running_end_after_max_duration() -> None:
    loop = _loop(max_duration=0.02, sim_clock=True, command_timeout=0.0)
    assert loop.step(0, 0.0) is None              # not started
    loop.start(0, 0.0)
    loop.on_command((1.0, 1.0), None, 0, 0.0)
    assert [o.stamp for o in (loop.step(0, 0.0), loop.step(0, 0.0))] == [  # type: ignore
        10_000_000, 20_000_000]
    assert loop.step(0, 0.0) is None and loop.finished and loop.k == 2
    assert loop.step(0, 0.0) is None and len(loop.log) == 1   # said once


def test_lockstep_drive_with_the_control_law_equals_simulate_scalar() -> None:
    """The loop stepped by its answers is the offline scalar simulation, bit for bit."""
    cfg = load_config(CONFIG)
    prm = cfg.controller
    dt = prm.dt
    loop = robot_loop_from_flat({**cfg.params['sim_robot'], 'lockstep': True})
    assert loop.robot == prm.robot and loop.cfg.dt == dt and cfg.disturbance.enabled
    k_steps = 100
    out = loop.start(0, 0.0)
    mem = None
    states = [out.state]
    for k in range(k_steps):
        x = out.state   # the heading through the Odometry quaternion, as the controller reads it
        meas = (x[0], x[1], yaw_roundtrip(x[2]), x[3], x[4])
        ref = cfg.trajectory.sample(k * dt)
        ref = ref._replace(theta=yaw_roundtrip(ref.theta))
        mem = initial_memory(ref, prm) if mem is None else mem
        cmd = control(meas, ref, mem, prm, SCALAR)
        mem = advance_memory(mem, cmd, dt)
        nxt = loop.on_command((cmd.tau_r, cmd.tau_l), out.stamp, 0, 0.0)
        assert nxt is not None and nxt.stamp == sec_to_ns((k + 1) * dt)
        out = nxt
        states.append(out.state)
    off = simulate(cfg.trajectory, [RunSpec(prm, cfg.initial_pose, cfg.initial_velocity,
                                            cfg.disturbance)], k_steps * dt, dt,
                   backend='scalar', yaw_through_quaternion=True)
    assert [tuple(row) for row in off.state[0].tolist()] == states
    # not trivially: without the disturbance the run differs
    quiet = simulate(cfg.trajectory, [RunSpec(prm, cfg.initial_pose, cfg.initial_velocity,
                                              QUIET)], k_steps * dt, dt, backend='scalar',
                     yaw_through_quaternion=True)
    assert abs(quiet.state[0, -1, 0] - states[-1][0]) > 1e-6


def test_the_disturbance_is_the_seeded_sequence_held_over_its_period() -> None:
    dist = DisturbanceParams(variance=0.2, period=0.02, seed=11)
    loop = _loop(dist, sim_clock=True, command_timeout=0.0)
    loop.start(0, 0.0)
    loop.on_command((0.0, 0.0), None, 0, 0.0)
    seq = DisturbanceSequence(dist)
    v = 0.0
    for k in range(6):
        out = loop.step(0, 0.0)
        assert out is not None
        v -= seq.samples(k // 2 + 1)[k // 2][0] * DT   # held 2 steps, subtracted as in (8)
        assert out.state[3] == pytest.approx(v, abs=1e-15)


def test_the_three_loops_in_lockstep_equal_simulate_scalar() -> None:
    """
    The three loops chained as the lockstep nodes chain them (reference, controller, robot).

    The messages' only arithmetic is done here too: headings through the
    quaternion (odometry, trajectory points, unwrapped as msg_to_trajectory
    does) and times through integer ns. The result is the offline twin of
    test_trajectory_lockstep.py, without DDS.
    """
    cfg = load_config(CONFIG)
    dt = cfg.dt
    sched = ReferenceScheduler(cfg.trajectory, SchedulerConfig.from_flat(
        {**cfg.params['reference_publisher'], 'lockstep': True, 'duration': RUN}))
    sampled, start = sched.trajectory()
    pts, prev = [], None
    for r in sampled.points:   # what trajectory_to_msg + msg_to_trajectory do to a point
        th = float(yaw_roundtrip(r.theta))
        th = th if prev is None else prev + math.remainder(th - prev, 2.0 * math.pi)
        prev = th
        pts.append(r._replace(t=sec_to_ns(r.t) / NS, theta=th))
    ctl = ControllerLoop(cfg.controller, LoopConfig(dt=dt, lockstep=True))
    ctl.on_trajectory(start, 'odom', SampledTrajectory.from_points(pts))
    robot = robot_loop_from_flat({**cfg.params['sim_robot'], 'lockstep': True})
    k_steps = int(round(RUN / dt))
    out: OdomOut | None = robot.start(0, 0.0)
    states = []
    while out is not None:
        states.append(out.state)
        x = out.state
        ctl.on_odometry(out.stamp, (x[0], x[1], float(yaw_roundtrip(x[2])), x[3], x[4]), 'odom',
                        0.0)
        steps = ctl.lockstep_steps(0.0)
        assert len(steps) == 1 and steps[0].stamp == out.stamp and steps[0].cmd is not None
        cmd = steps[0].cmd
        out = robot.on_command((cmd.tau_r, cmd.tau_l), steps[0].stamp, 0, 0.0)
        if len(states) > k_steps:
            break
    assert len(states) == k_steps + 1
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    off = simulate(_QuatReference(cfg.trajectory), [spec], RUN, dt, backend='scalar',
                   yaw_through_quaternion=True)
    err = max(math.hypot(s[0] - o[0], s[1] - o[1]) for s, o in zip(states, off.state[0]))
    assert err <= 1e-9, err
    assert math.hypot(states[-1][0] - states[0][0], states[-1][1] - states[0][1]) > 0.5


class _QuatReference:
    """A trajectory whose heading went through yaw -> quaternion -> yaw (test_lockstep's)."""

    def __init__(self, traj: Any) -> None:
        self.traj = traj
        self.duration = traj.duration

    def sample(self, t: float) -> Any:
        r = self.traj.sample(t)
        return r._replace(theta=float(yaw_roundtrip(r.theta)))
