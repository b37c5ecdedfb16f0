"""
End to end: ``smc-tracker run`` (four node processes over DDS) against the offline simulation.

Condition 2 with the proposed law, from the package's ``config/smc_tracker.yaml``.
Each test runs the command on its own DDS domain with localhost discovery,
then reads the bag back with ``rosbags``: the lockstep run in the test's
process with its nodes forked from the zygote (``zygote.run_cli``), the
real-time run as the real command, a subprocess with a fresh interpreter per node.

- ``test_run_lockstep``: deterministic run on simulation time (its first
  2 s): every stream is gap-free (no gap longer than two control periods),
  every control step has its command, and the tracking error equals the
  offline simulation's, step for step.
- ``test_run_real_time_smoke_then_ctrl_c``: the default command (wall clock,
  the only real-time run of the suite), stopped by Ctrl-C after 1 s of it:
  every node exits 0, the bag is complete and holds every stream. How close a
  real-time run comes to offline is a measurement: ``bench/realtime_check.py``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from smc_tracker.analysis.align import aligned_series
from smc_tracker.core.metrics import METRIC_KEYS, SEGMENT_KEYS
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.interface import CONTROLLER_STATE_FIELDS
from smc_tracker.launcher.bag import read_bag_run
from smc_tracker.params import load_config
import zygote

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'smc_tracker.yaml'
DURATION = 2.0  # [s] of the lockstep run: the transient, where the error changes most


def run_cli(tmp_path: Path, domain_id: int, *extra: str) -> tuple[Path, dict[str, Any], str]:
    """Run ``smc-tracker run`` to a bag in ``tmp_path`` (zygote.run_cli); bag, metrics, output."""
    bag = tmp_path / 'bag'
    out_json = tmp_path / 'metrics.json'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    code, output = zygote.run_cli(['run', '--bag', str(bag), '--json', str(out_json),
                                   '--domain-id', str(domain_id), '--quiet', *extra],
                                  tmp_path, env)
    assert code == 0, output
    return bag, json.loads(out_json.read_text()), output


def offline_error() -> tuple[np.ndarray, np.ndarray]:
    """Simulate the same config offline; return time [s] and position error [m]."""
    cfg = load_config(CONFIG)
    spec = RunSpec(params=cfg.controller, initial_pose=cfg.initial_pose,
                   disturbance=cfg.disturbance)
    run = simulate(cfg.trajectory, [spec], cfg.duration, cfg.dt).run(0)
    err = np.hypot(run.signal('xe'), run.signal('ye'))
    return run.t[:len(err)], err


def bag_topics(bag: Path) -> dict[str, int]:
    """Count the messages per topic by reading the bag."""
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for conn, _t, _d in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def recorded_error(bag: Path, duration: float) -> tuple[Any, np.ndarray, np.ndarray]:
    """Read the run (trimmed to ``duration``): control-step times [s], position errors [m]."""
    run = read_bag_run(bag, '', duration)
    s = aligned_series(run)
    return run, s['t'], np.hypot(s['xe'], s['ye'])


def max_gap(t: np.ndarray) -> float:
    """Return the longest interval [s] between consecutive samples."""
    return float(np.diff(np.sort(t)).max())


@pytest.mark.load_tolerant   # a lockstep run: no timing in it
@pytest.mark.ros
def test_run_lockstep(tmp_path: Path, ros_domain: int) -> None:
    cfg = load_config(CONFIG)
    dt = cfg.dt
    bag, metrics, out = run_cli(tmp_path, ros_domain, '--lockstep', '--duration', str(DURATION))
    counts = bag_topics(bag)
    steps = round(DURATION / dt)
    run, t, err = recorded_error(bag, DURATION)
    # where a stream is short (start, middle or end), and what the recorder said
    spans = {'odom': run.odom_t, 'reference': run.ref_t, 'controller_state': run.state_field('t')}
    where = {n: (len(v), round(float(v.min() - run.t0), 3), round(float(v.max() - run.t0), 3),
                 round(max_gap(v), 3)) for n, v in spans.items() if len(v) > 1}
    rec_log = bag.parent / 'bag_logs' / 'bag_recorder.log'
    said = rec_log.read_text()[-1500:] if rec_log.is_file() else ''
    for topic in ('/odom', '/reference', '/wheel_torques', '/controller_state'):
        assert counts.get(topic, 0) >= steps, (topic, counts, '(n, first, last, max gap)',
                                               where, said)
    # the layout label the controller wrote is the interface module's, field for field
    assert run.state_fields == CONTROLLER_STATE_FIELDS, run.state_fields
    # no gap longer than two control periods, over the whole run, in every stream
    assert max_gap(run.odom_t) <= 2 * dt + 1e-9
    assert max_gap(run.ref_t) <= 2 * dt + 1e-9
    assert max_gap(run.state_field('t')) <= 2 * dt + 1e-9
    assert run.odom_t[-1] - run.t0 >= DURATION - dt
    # one command per control step: wheel_torques and the tracking rows (status 0) of
    # controller_state agree row by row (rows of other status report waiting, stale, ...)
    ok = run.state_field('status') == 0
    assert len(run.command) == ok.sum() == steps, (len(run.command), ok.sum(), steps)
    np.testing.assert_array_equal(run.command[:, 0], run.state_field('tau_r')[ok])
    np.testing.assert_array_equal(run.command[:, 1], run.state_field('tau_l')[ok])
    # the same computation as offline: the error is the offline one at every step
    t_off, e_off = offline_error()
    assert len(t) == steps and t[0] == 0.0, (len(t), t[:3])
    diff = np.abs(err - np.interp(t, t_off, e_off))
    worst = int(diff.argmax())
    assert diff.max() < 1e-9, f'max |e_ros - e_offline| = {diff[worst]:.3g} m at {t[worst]} s'
    assert set(metrics) == set(METRIC_KEYS + SEGMENT_KEYS)
    assert metrics['finite'] is True


@pytest.mark.load_tolerant   # exit codes and streams present: no figure of the run
@pytest.mark.ros
def test_run_real_time_smoke_then_ctrl_c(tmp_path: Path, ros_domain: int) -> None:
    """
    The real-time path once: Ctrl-C mid-run, every node exits 0, every stream is in the bag.

    Its figures (the error against offline, gaps, rates) are measured by
    ``bench/realtime_check.py`` (``bench/results/realtime_*.json``), not here.
    """
    bag = tmp_path / 'bag'
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    cmd = [sys.executable, '-u', '-m', 'smc_tracker.cli', 'run', '--bag', str(bag),
           '--domain-id', str(ros_domain)]
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # progress lines: the run is under way
            if line.startswith('t = ') and float(line.split()[2]) >= 1.0:
                break
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=120)   # a hang
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, rest
    stopped = next(ln for ln in rest.splitlines() if ln.startswith('nodes stopped:'))
    for node in ('bag_recorder 0', 'smc_controller 0', 'reference_publisher 0', 'sim_robot 0'):
        assert node in stopped, stopped
    assert 'metrics from' in rest
    info = (bag / 'metadata.yaml').read_text()
    assert "complete: 'true'" in info
    counts = bag_topics(bag)
    for topic in ('/odom', '/reference', '/wheel_torques', '/controller_state',
                  '/reference_path'):
        assert counts.get(topic, 0) >= 1, (topic, counts)
    logs = tmp_path / 'bag_logs'
    assert {p.name for p in logs.glob('*.log')} == {
        'bag_recorder.log', 'smc_controller.log', 'reference_publisher.log', 'sim_robot.log'}
