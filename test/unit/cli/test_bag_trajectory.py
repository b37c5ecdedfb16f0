"""
Bags with the tracked trajectory: analyze and replay --reevaluate evaluate it at each stamp.

A synthetic bag (``bagfactory``) holds a closed-loop run, its point stream
deliberately late by 5 ms (a stale pairing) and the ``active_trajectory``
the controller tracked. Read with the trajectory, the errors equal the
simulation's exactly; read from the points, they carry the 5 ms lag; the
run says which source it used, and so does ``analyze``'s output.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from bagfactory import (array_msg, odom_msg, reference_msg, simulated_run, T0_NS,
                        trajectory_msg, write_bag)
import numpy as np
import pytest
from smc_tracker.analysis.align import aligned_series
from smc_tracker.bag.read import read_run
from smc_tracker.core.references import condition2
from smc_tracker.core.trajectory import from_reference

LAG = 0.005  # [s] the point stream's lag


def _bag(tmp_path: Path, with_trajectory: bool) -> tuple[Path, dict]:
    run, _prm = simulated_run(duration=2.0, dt=0.01)
    traj = condition2()
    msgs = []
    for k, t in enumerate(run.t):
        ns = T0_NS + int(round(float(t) * 1e9))
        st = run.state[k]
        if not np.all(np.isfinite(st)):
            break
        msgs.append(('/odom', 'nav_msgs/msg/Odometry', ns + 20_000,
                     odom_msg(ns, *(float(c) for c in st))))
        # the point of the stream at this stamp holds the reference of LAG earlier
        r = traj.sample(max(0.0, float(t) - LAG))
        msgs.append(('/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', ns + 10_000,
                     reference_msg(ns, float(t), np.array(r))))
        if k < len(run.signal('tau_r')):
            msgs.append(('/wheel_torques', 'std_msgs/msg/Float64MultiArray', ns + 30_000,
                         array_msg([float(run.signal('tau_r')[k]),
                                    float(run.signal('tau_l')[k])])))
    if with_trajectory:
        sampled = from_reference(traj, 17.0, 0.05)
        msgs.append(('/active_trajectory', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
                     T0_NS + 1_000, trajectory_msg(T0_NS, list(sampled.points))))
    return write_bag(tmp_path / ('traj' if with_trajectory else 'points'), msgs), run


def test_recorded_trajectory_is_evaluated_at_each_odometry_stamp(tmp_path: Path) -> None:
    bag, run = _bag(tmp_path, True)
    rd = read_run(bag)
    assert rd.reference_source.startswith('/active_trajectory (1 trajectory message(s)')
    s = aligned_series(rd)
    n = len(s['t'])
    # the same errors as the simulation that made the run (it sampled condition 2 exactly)
    assert np.max(np.abs(s['xe'] - run.signal('xe')[:n])) < 1e-9
    assert np.max(np.abs(s['ye'] - run.signal('ye')[:n])) < 1e-9
    # read from the (late) points instead: the lag shows, about v_r * LAG = 5 m/s * 5 ms
    pts = read_run(bag, trajectory=None)
    assert pts.reference_source.startswith('/reference (point stream')
    sp = aligned_series(pts)
    lagged = np.hypot(sp['xr'] - s['xr'], sp['yr'] - s['yr'])
    assert np.median(lagged[10:]) == pytest.approx(5.0 * LAG, rel=1e-3)


def test_a_bag_without_trajectory_uses_the_points(tmp_path: Path) -> None:
    bag, _run = _bag(tmp_path, False)
    rd = read_run(bag)
    assert rd.reference_source.startswith('/reference (point stream')


@pytest.mark.slow
def test_analyze_and_replay_say_which_reference_they_used(tmp_path: Path) -> None:
    bag, _run = _bag(tmp_path, True)
    for cmd in (['analyze', str(bag)], ['replay', str(bag), '--reevaluate']):
        out = subprocess.run([sys.executable, '-m', 'smc_tracker.cli', *cmd],
                             capture_output=True, text=True, timeout=120,
                             cwd=Path(__file__).resolve().parents[3])
        assert out.returncode == 0, out.stdout + out.stderr
        assert 'reference: /active_trajectory' in out.stdout, out.stdout
