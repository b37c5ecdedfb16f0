"""
``smc-tracker analyze`` on a lockstep ROS run equals the offline simulation (domain 141).

What is compared: the package's ``config/smc_tracker.yaml`` (Condition 2,
law (21), seeded disturbance, dt = 0.01 s) is run for 4.5 s by
``smc-tracker run --lockstep`` (four node processes over DDS on localhost,
recorded to an MCAP bag; the command runs in the test's process, its nodes
forked from the zygote); ``smc-tracker analyze BAG --duration 4.5 --json``
measures the bag. The offline twin is ``core.simulate.simulate`` of the same
config with ``backend='scalar', yaw_through_quaternion=True`` (the nodes'
float arithmetic, headings through the messages' quaternions), measured by
``core.metrics.metrics_of_run``. Every key of ``METRIC_KEYS`` must agree to
1e-9 relative (None and booleans exactly).

Time bases: the bag's stamps are simulation time; ``analyze`` measures
t = stamp - t0 (t0 = first reference stamp minus its time_from_start), and
``--duration S`` keeps the control steps with t in [0, S), the K = S / dt
steps k dt (k < K) at which the offline run controls. The test checks that
the analyzed steps are exactly these times before comparing the metrics.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from smc_tracker.analysis.bags import analyze_bags
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.metrics import METRIC_KEYS, metrics_of_run, SEGMENT_KEYS
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.params import load_config
import zygote

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'smc_tracker.yaml'
DURATION = 4.5   # [s] of Condition 2: 450 control steps at dt = 0.01 s
REL_TOL = 1e-9


def _cli(tmp_path: Path, domain: int, *args: str) -> str:
    """Run ``smc-tracker ARGS`` (in this process, its nodes forked: zygote.run_cli); output."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    code, out = zygote.run_cli(args, tmp_path, env)
    assert code == 0, out
    return out


def _offline(seed: int | None = None) -> dict[str, Any]:
    cfg = load_config(CONFIG)
    dist = cfg.disturbance
    if seed is not None:
        dist = DisturbanceParams(enabled=dist.enabled, variance=dist.variance,
                                 period=dist.period, clip=dist.clip, seed=seed)
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, dist)
    return simulate(cfg.trajectory, [spec], DURATION, cfg.dt, backend='scalar',
                    yaw_through_quaternion=True).run(0)


def _differs(a: Any, b: Any) -> float:
    """Relative difference of two metric values (0 when equal, inf when of another kind)."""
    if a is None or b is None or isinstance(a, bool) or isinstance(b, bool):
        return 0.0 if a == b else math.inf
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


@pytest.mark.load_tolerant   # a lockstep run: no timing in it
@pytest.mark.ros
def test_analyze_lockstep_equals_offline(tmp_path: Path, ros_domain: int) -> None:
    cfg = load_config(CONFIG)
    assert cfg.trajectory_name == 'condition2' and cfg.dt == 0.01
    assert cfg.disturbance.enabled  # the runs are disturbed: the match is not a trivial one
    bag = tmp_path / 'bag'
    _cli(tmp_path, ros_domain, 'run', '--lockstep', '--duration', str(DURATION), '--bag', str(bag),
         '--domain-id', str(ros_domain), '--quiet')
    out_json = tmp_path / 'analyze.json'
    out = _cli(tmp_path, ros_domain, 'analyze', str(bag), '--duration', str(DURATION),
               '--json', str(out_json))
    ros = json.loads(out_json.read_text())
    assert set(ros) == set(METRIC_KEYS + SEGMENT_KEYS), out

    off_run = _offline()
    off = metrics_of_run(off_run)
    k_steps = int(round(DURATION / cfg.dt))

    # the same control steps: t = stamp - t0 = k dt, k < K (as offline)
    res = analyze_bags([str(bag)], duration=DURATION)[0]
    t = res['series'].t
    rd = res['run']
    st_t = rd.state_field('t') if rd.has_state and 't' in rd.state_fields else None
    assert res['source'] == 'controller_state', (
        f'topics {rd.counts}, state topic {rd.state_topic!r}, {len(rd.state)} state rows, '
        f'fields {rd.state_fields[:3]}..., t0 {rd.t0!r}, state t '
        f'{None if st_t is None or not len(st_t) else (float(st_t.min()), float(st_t.max()))}, '
        f'odometry t {float(rd.odom_t[0]) if len(rd.odom_t) else None}..'
        f'{float(rd.odom_t[-1]) if len(rd.odom_t) else None}')
    assert len(t) == k_steps, (len(t), k_steps)
    np.testing.assert_allclose(t, off_run.t[:-1], rtol=0, atol=1e-9)
    assert res['run'].odom_t[-1] - res['run'].t0 < DURATION

    bad = {k: (ros[k], off[k]) for k in METRIC_KEYS if _differs(ros[k], off[k]) > REL_TOL}
    assert not bad, f'analyze vs offline differ (key: (ros, offline)): {bad}'
    # with the default limits no law reaches S before the step at 3 s (docs/paper.md
    # section 9); after it the surface is reached within the segment
    assert ros['finite'] is True and ros['segments'] == 2
    assert ros['segment_reaching_times_s'][1] is not None

    # the comparison can fail: another disturbance realisation changes every error metric
    other = metrics_of_run(_offline(seed=cfg.disturbance.seed + 1))
    for k in ('rms_position_error_m', 'final_position_error_m', 'chattering_rms_u1_m_s2',
              'control_effort'):
        assert _differs(ros[k], other[k]) > 1e-6, k


def _synthetic_run(n: int = 50, dt: float = 0.01) -> Any:
    """Build the RunData of n steps k dt and 3 later 'waiting' controller_state rows at t = 0."""
    from smc_tracker.bag.run_data import RunData
    from smc_tracker.interface import CONTROLLER_STATE_FIELDS
    t = np.arange(n) * dt
    pose = np.column_stack([t, 0.1 + 0 * t, 0 * t])
    ref = np.column_stack([t + 0.05, 0 * t, 0 * t])
    fields = CONTROLLER_STATE_FIELDS
    rows = np.zeros((n + 3, len(fields)))
    rows[:n, fields.index('t')] = t
    rows[:n, fields.index('s1')] = np.sin(t)
    rows[:n, fields.index('u1')] = np.cos(t)
    # after a clock reset: 'waiting' rows stamped 0 with no computed command (here 99)
    rows[n:, fields.index('status')] = 1.0
    rows[n:, fields.index('s1')] = 99.0
    return RunData(path='synthetic', storage='none', topics={}, counts={}, odom_topic='/odom',
                   reference_topic='/reference', state_topic='/controller_state',
                   odom_t=t, odom_pose=pose, odom_twist=np.zeros((n, 2)), ref_t=t.copy(),
                   ref_pose=ref, ref_vel=np.zeros((n, 2)), ref_accel=np.zeros((n, 2)),
                   ref_time_from_start=t.copy(), state_fields=fields, state=rows,
                   command_t=t.copy(), command=np.ones((n, 2)), command_stamped=True)


def test_trim_is_half_open_and_waiting_rows_answer_nothing() -> None:
    from smc_tracker.analysis.align import aligned_series
    from smc_tracker.bag.run_data import trim_run
    run = _synthetic_run()
    s = aligned_series(run)
    assert len(s['t']) == 50
    np.testing.assert_array_equal(s['s1'], np.sin(run.odom_t))  # not the waiting rows' 99
    cut = trim_run(run, 0.2)   # steps k dt with k < 20, as an offline run of 0.2 s
    assert len(cut.odom_t) == 20 and len(cut.ref_t) == 20 and len(cut.command_t) == 20
    assert cut.odom_t[-1] == pytest.approx(0.19)
    assert len(aligned_series(cut)['t']) == 20
    with pytest.raises(ValueError):
        trim_run(run, 0.0)


def test_rows_block_grows_past_the_declared_count() -> None:
    from smc_tracker.bag.read import _Rows
    rows = _Rows(3, capacity=2)
    for i in range(100):
        rows.append((i, 2 * i, 3 * i))
    a = rows.array()
    assert a.shape == (100, 3) and a[99, 2] == 297 and a[0, 1] == 0
