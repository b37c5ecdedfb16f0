"""
Two robots on one graph: two ``smc-tracker run --namespace`` at once, same DDS domain.

``robot1`` tracks Condition 2, ``robot2`` a circle (the config's defaults,
``--trajectory circle``). Both graphs share the domain, so any crosstalk
(a controller taking the other robot's odometry or reference, a robot taking
the other's torques) would show: each bag must hold only its own namespace's
topics, its reference must be its own trajectory, and its robot must end
nearer its own trajectory's end than the other's (24 m apart after 5 s). The
graphs run on the wall clock (two lockstep graphs on one domain would share
``/clock``): how closely each tracks is a measurement, not checked here.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from smc_tracker.analysis.align import aligned_series
from smc_tracker.core.references import Circle
from smc_tracker.launcher.bag import read_bag_run
from smc_tracker.params import load_config

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'smc_tracker.yaml'
DURATION = 5.0  # [s] the two trajectories' ends 24 m apart


def start_run(tmp_path: Path, domain: int, ns: str, *extra: str) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    cmd = [sys.executable, '-m', 'smc_tracker.cli', 'run', '--namespace', ns,
           '--domain-id', str(domain), '--duration', str(DURATION), '--quiet',
           '--bag', str(tmp_path / ns), '--json', str(tmp_path / f'{ns}.json'), *extra]
    return subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


@pytest.mark.ros
@pytest.mark.load_tolerant   # topics, identities, which end each robot is near
def test_two_robots_no_crosstalk(tmp_path: Path, ros_domain: int) -> None:
    procs = {'robot1': start_run(tmp_path, ros_domain, 'robot1'),
             'robot2': start_run(tmp_path, ros_domain, 'robot2', '--trajectory', 'circle')}
    outputs = {}
    try:
        for ns, p in procs.items():
            outputs[ns], _ = p.communicate(timeout=240)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    for ns, p in procs.items():
        assert p.returncode == 0, outputs[ns]

    cfg = load_config(CONFIG)
    trajectories = {'robot1': cfg.trajectory, 'robot2': Circle()}
    final_pos = {}
    for ns in ('robot1', 'robot2'):
        with Reader(tmp_path / ns) as reader:
            topics = {c.topic for c in reader.connections}
            counts = {c.topic: c.msgcount for c in reader.connections}
        # /diagnostics is the graph's one health topic (both runs' nodes publish on it)
        assert all(t.startswith(f'/{ns}/') or t in ('/clock', '/diagnostics')
                   for t in topics), topics
        for t in ('odom', 'reference', 'wheel_torques', 'controller_state'):
            assert counts[f'/{ns}/{t}'] > 10, counts
        run = read_bag_run(tmp_path / ns, ns, DURATION)
        # the reference recorded is this robot's own trajectory
        tr = run.ref_t - run.t0
        own = np.array([[r.x, r.y] for r in (trajectories[ns].sample(t) for t in tr)])
        np.testing.assert_allclose(run.ref_pose[:, :2], own, atol=1e-6)
        assert len(aligned_series(run)['t']) > 10            # the controller tracked it
        assert 'final_position_error_m' in json.loads((tmp_path / f'{ns}.json').read_text())
        final_pos[ns] = run.odom_pose[-1, :2]
    # the two references end far apart: each robot ends nearer its own end than the other's
    ends = {ns: trajectories[ns].sample(DURATION) for ns in trajectories}
    assert np.hypot(ends['robot1'].x - ends['robot2'].x, ends['robot1'].y - ends['robot2'].y) > 5.0
    for ns, other in (('robot1', 'robot2'), ('robot2', 'robot1')):
        own = np.hypot(*(final_pos[ns] - [ends[ns].x, ends[ns].y]))
        far = np.hypot(*(final_pos[ns] - [ends[other].x, ends[other].y]))
        assert own < far, (ns, own, far)
