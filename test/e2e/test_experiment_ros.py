"""
``smc-tracker experiment --ros`` on a tiny setting (domain 143).

One case (``smc``, law (21)), Condition 2 cut to 2 s, one seed: one lockstep
ROS run of the four nodes over DDS (localhost), recorded to a bag, measured
by the analyze code (the command runs in the test's process, its nodes forked
from the zygote: ``zygote.run_cli``). The test reads the report's metric table back and checks
each bag value against an offline simulation the test runs itself (the
package config with the experiment's limits, Condition 2, 2 s, ``backend='scalar',
yaw_through_quaternion=True``), and the report's own offline and difference
columns.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import pytest
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.metrics import METRIC_KEYS, metrics_of_run
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.params import load_config
import zygote

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'smc_tracker.yaml'
DURATION = 2.0   # [s]
REL_TOL = 1e-9   # the report prints 10 significant digits (rounding <= 5e-10 relative)


def _offline(seed: int) -> dict[str, Any]:
    cfg = load_config(CONFIG)
    assert cfg.trajectory_name == 'condition2' and cfg.controller.law == 'proposed'
    d = cfg.disturbance
    dist = DisturbanceParams(enabled=d.enabled, variance=d.variance, period=d.period,
                             clip=d.clip, seed=seed)
    # the experiment's limits, as `experiment --ros` (limits on) writes them into the run
    prm = cfg.controller.with_(limits=LimitParams.experiment())
    spec = RunSpec(prm, cfg.initial_pose, cfg.initial_velocity, dist)
    run = simulate(cfg.trajectory, [spec], DURATION, cfg.dt, backend='scalar',
                   yaw_through_quaternion=True).run(0)
    return metrics_of_run(run)


def _cell(text: str) -> Any:
    if text == 'null':
        return None
    if text in ('true', 'false'):
        return text == 'true'
    return float(text)


def _close(a: Any, b: Any, tol: float = REL_TOL) -> bool:
    if a is None or b is None or isinstance(a, bool) or isinstance(b, bool):
        return a == b
    return abs(a - b) <= tol * max(abs(a), abs(b), 1e-300)


def _metric_rows(report: str) -> dict[str, list[str]]:
    """Metric -> cells of the 'Every metric' table (one run in this test)."""
    section = report.split('## Every metric', 1)[1].split('\n## ', 1)[0]
    rows: dict[str, list[str]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 6 and cells[0].startswith('condition2 '):
            rows[cells[1]] = cells
    return rows


@pytest.mark.load_tolerant   # lockstep runs: the same numbers under any load
@pytest.mark.ros
def test_experiment_ros_tiny(tmp_path: Path, ros_domain: int) -> None:
    out = tmp_path / 'report'
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(ros_domain)
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    code, text = zygote.run_cli(
        ['experiment', '--ros', '--out', str(out), '--cases', 'smc-proposed', '--conditions',
         'condition2', '--test-duration', str(DURATION), '--domain-id', str(ros_domain),
         '--bags', str(tmp_path / 'bags')], tmp_path, env)
    assert code == 0, text
    report = (out / 'ros_reproduction.md').read_text()
    assert '--ros' in report and f'`ROS_DOMAIN_ID` {ros_domain})' in report
    for kind in ('xy', 'errors', 'surfaces', 'controls'):
        assert (out / 'figures_ros' / f'condition2_{kind}.png').stat().st_size > 1000
    assert (tmp_path / 'bags' / 'condition2-smc-proposed-s0' / 'metadata.yaml').is_file()
    # the run's parameter file is the package config with the case applied
    run_cfg = load_config(tmp_path / 'bags' / 'condition2-smc-proposed-s0.yaml')
    assert (run_cfg.controller.law, run_cfg.controller.controller) == ('proposed', 'smc')
    assert run_cfg.duration == DURATION and run_cfg.disturbance.seed == 0

    rows = _metric_rows(report)
    assert set(METRIC_KEYS) <= set(rows), sorted(rows)
    off = _offline(seed=0)
    for k in METRIC_KEYS:
        _run, _key, ros_txt, off_txt, abs_txt, rel_txt = rows[k]
        ros, offline = _cell(ros_txt), _cell(off_txt)
        assert _close(ros, off[k]), (k, ros, off[k])        # bag vs this test's simulation
        assert _close(offline, off[k]), (k, offline, off[k])  # the report's offline column
        assert float(rel_txt) <= 1e-9, (k, rel_txt)
        assert math.isfinite(float(abs_txt))
    assert off['finite'] is True and off['rms_position_error_m'] > 0.1
    # the check can fail: another seed's run gives other numbers than the bag's
    other = _offline(seed=1)
    assert not _close(_cell(rows['control_effort'][2]), other['control_effort'], 1e-6)
