"""
A bag of another recorder, only ``odom`` and ``reference``: the controller's tracking error.

The run is a closed-loop simulation on the 1 m/s circle at 50 Hz (the
controller's own errors, what its ``controller_state`` carries, are the
run's xe, ye, the); the bag holds its odometry and a 100 Hz ``reference``
stream whose stamps fall between the odometry stamps (the point at the
start, then 3 ms after it, every 10 ms), as a real-time reference
publisher's ticks do.
``analyze`` (and ``replay --reevaluate``, through the same reader) must
give the controller's errors: the stream interpolated at each odometry
stamp, not the latest point before it (up to 10 ms, 1 cm, behind).
"""

from __future__ import annotations

import math
from pathlib import Path

from bagfactory import odom_msg, reference_msg, run_messages, T0_NS, trajectory_msg, write_bag
import numpy as np
import pytest
from smc_tracker.analysis.bags import analyze_bags
from smc_tracker.bag.read import read_run
from smc_tracker.bag.reference import stream_rows
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.references import Circle
from smc_tracker.core.simulate import RunSpec, simulate_one
from smc_tracker.core.trajectory import from_reference

DT = 0.02          # [s] odometry and control period (a 50 Hz robot)
DURATION = 4.0     # [s]
TRAJ = Circle(speed=1.0)


def _run() -> tuple[object, ControllerParams]:
    prm = ControllerParams(dt=DT)
    run = simulate_one(TRAJ, RunSpec(params=prm, initial_pose=(2.05, -0.03, 1.5)), DURATION,
                       DT, backend='scalar', yaw_through_quaternion=True)
    return run, prm


def _stream(offset_ms: int = 3) -> list:
    """Return the stream: the point at the start (the first odometry), then every 10 ms."""
    out = []
    ticks = [offset_ms * 1_000_000 + j * 10_000_000 for j in range(int(DURATION / 0.01))]
    for t_ns in [0] + ticks:
        r = TRAJ.sample(t_ns * 1e-9)
        out.append(('/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
                    T0_NS + t_ns + 5_000, reference_msg(T0_NS + t_ns, t_ns * 1e-9, np.array(r))))
    return out


def _odom(run: object) -> list:
    out = []
    for k in range(len(run.t)):   # type: ignore[attr-defined]
        ns = T0_NS + int(round(float(run.t[k]) * 1e9))   # type: ignore[attr-defined]
        out.append(('/odom', 'nav_msgs/msg/Odometry', ns + 20_000,
                    odom_msg(ns, *(float(c) for c in run.state[k]))))   # type: ignore
    return out


def test_a_stream_between_the_odometry_stamps_gives_the_controllers_errors(
        tmp_path: Path) -> None:
    run, prm = _run()
    bag = write_bag(tmp_path / 'other_recorder', _odom(run) + _stream())
    res = analyze_bags([str(bag)], params=prm, auto_dt=False)[0]
    data = res['run']
    assert data.reference_source.startswith('/reference (point stream, interpolated')
    assert data.t0 == pytest.approx(T0_NS * 1e-9, abs=1e-9)   # the run's start
    series = res['series']
    k = np.rint(series.t / DT).astype(int)
    assert k.tolist() == list(range(len(run.t)))
    steps = k < run.steps   # the last state (t = 4 s) took no control step
    worst = 0.0
    for name in ('xe', 'ye', 'the'):
        diff = np.abs(series.signal(name)[steps] - run.signal(name)[k[steps]])
        worst = max(worst, float(diff.max()))
    # the controller's errors to 1e-7 (the 10 ms between two points cost about 1e-9 m)
    assert worst < 1e-7, worst
    # and its metrics: the same as from its active_trajectory and controller_state
    own = run_messages(run, state=True, command=False)
    own = [m for m in own if m[0] != '/reference']
    own.append(('/active_trajectory', 'trajectory_msgs/msg/MultiDOFJointTrajectory', T0_NS,
                trajectory_msg(T0_NS, list(from_reference(TRAJ, DURATION + 1.0, 0.05).points))))
    ref_bag = write_bag(tmp_path / 'own', own)
    # over the same control steps: the state at t = 4 s took none
    res = analyze_bags([str(bag)], params=prm, auto_dt=False, duration=DURATION)[0]
    ref = analyze_bags([str(ref_bag)], params=prm, auto_dt=False, duration=DURATION)[0]
    assert res['samples'] == ref['samples'] == run.steps
    assert ref['run'].reference_source.startswith('/active_trajectory')
    for key in ('rms_position_error_m', 'steady_rms_position_error_m',
                'final_position_error_m'):
        assert res['metrics'][key] == pytest.approx(ref['metrics'][key], rel=1e-6, abs=1e-9)
    assert ref['metrics']['rms_position_error_m'] > 1e-3   # an error to measure at all


def test_stream_rows_take_a_point_of_the_same_stamp_and_do_not_bridge_a_moved_start() -> None:
    pts = []
    for j, (stamp, tfs) in enumerate([(1.00, 0.50), (1.01, 0.51), (1.02, 0.52),
                                      (1.03, 0.40)]):   # the start moved 0.13 s later
        r = TRAJ.sample(tfs)
        pts.append((stamp, r.x, r.y, r.theta, r.v, r.w, r.a, r.alpha, tfs))
        del j
    ra = np.array(pts)
    rows = stream_rows(ra, np.array([0.99, 1.01, 1.015, 1.025, 1.04]))
    assert rows[:, 0].tolist() == [1.01, 1.015, 1.025, 1.03]   # none before the first point
    np.testing.assert_array_equal(rows[0], ra[1])              # the point of the same stamp
    mid = TRAJ.sample(0.515)
    assert math.hypot(rows[1, 1] - mid.x, rows[1, 2] - mid.y) < 1e-9
    assert rows[1, 8] == pytest.approx(0.515)
    # 1.025 s lies between points of two starts: the earlier point's arc, not a blend
    arc = TRAJ.sample(0.525)
    assert math.hypot(rows[2, 1] - arc.x, rows[2, 2] - arc.y) < 1e-9
    np.testing.assert_array_equal(rows[3], ra[3])              # the last point, held after


def test_replay_reevaluates_on_the_same_reference(tmp_path: Path) -> None:
    """``replay --reevaluate`` of the stream bag: the controller's s1, s2, u as recorded."""
    from smc_tracker.analysis.reevaluate import reevaluate
    run, prm = _run()
    state = [m for m in run_messages(run, state=True, command=False) if m[0] != '/reference']
    bag = write_bag(tmp_path / 'stream_and_state', state + _stream())
    data = read_run(str(bag))
    assert data.reference_source.startswith('/reference (point stream')
    rep = reevaluate(data, prm)
    assert rep['steps'] == run.steps
    for name in ('s1', 's2', 'u1', 'u2'):
        assert rep['signals'][name]['max_abs'] < 1e-6, (name, rep['signals'][name])
