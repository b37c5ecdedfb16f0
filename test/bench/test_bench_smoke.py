"""Smoke tests of the core benchmarks: tiny configurations, JSON shape, no timing limits."""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path
import subprocess
import sys
from typing import Any

from bench_json import load_result
import pytest

BENCH = Path(__file__).resolve().parents[2] / 'bench'
sys.path.insert(0, str(BENCH))
bench_control_step = importlib.import_module('bench_control_step')
bench_simulate = importlib.import_module('bench_simulate')


def _positive_finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _load(out: Path, name: str) -> dict[str, Any]:
    data = load_result(out, name)
    assert data['machine']['python'] and data['machine']['cpu_model']
    return data


def test_control_step_quick(tmp_path: Path) -> None:
    """Every controller/law pair is timed; numbers positive and finite; Kanayama ratio 1."""
    bench_control_step.run(quick=True, n_states=30, rounds=1, out_dir=tmp_path)
    data = _load(tmp_path, 'control_step')
    pairs = {(r['controller'], r['law']) for r in data['rows']}
    assert pairs == set(bench_control_step.configs())
    assert len(pairs) == 10
    for r in data['rows']:
        assert r['calls'] == data['settings']['states']
        for key in ('median_us', 'p99_us', 'p999_us', 'max_us', 'ratio_to_kanayama',
                    'block_mean_us'):
            assert _positive_finite(r[key]), (r['controller'], r['law'], key, r[key])
        assert r['p99_us'] >= r['median_us']
        assert r['max_us'] >= r['p99_us']
    kan = next(r for r in data['rows'] if r['controller'] == 'kanayama')
    assert kan['ratio_to_kanayama'] == pytest.approx(1.0)
    assert data['goal']['worst_median_us'] == max(r['median_us'] for r in data['rows'])
    assert isinstance(data['goal']['met'], bool)
    for r in data['numpy_backend_single_run']:
        assert _positive_finite(r['numpy_n1_median_us'])
    assert data['profile_smc_proposed'], 'profile is empty'


def test_sample_states_are_realistic() -> None:
    """States come from a Condition 2 run: finite, distinct, reference moving."""
    states = bench_control_step.sample_states(20, 0.5)
    assert len(states) == 20
    xs = {s[0][0] for s in states}
    assert len(xs) > 10
    assert all(all(math.isfinite(c) for c in s[0]) for s in states)
    assert all(s[1].v == 5.0 for s in states)  # first segment of Condition 2
    assert all(math.isfinite(s[2]) and s[2] >= 0.0 for s in states)


@pytest.mark.slow
def test_simulate_quick(tmp_path: Path) -> None:
    """Every batch row and both experiment estimates have positive finite numbers."""
    bench_simulate.run(quick=True, out_dir=tmp_path)
    data = _load(tmp_path, 'simulate')
    rows = [*data['batches'], data['circle_batch']]
    assert [b['runs'] for b in data['batches']] == [1, 100, 1000]
    for b in rows:
        for key in ('numpy_s_short', 'numpy_s_long', 'numpy_rate_end_to_end', 'scalar_rate',
                    'scalar_s', 'speedup_end_to_end', 'steps_long'):
            assert _positive_finite(b[key]), (b['runs'], key, b[key])
        assert b['steps_long'] > b['steps_short']
        assert _positive_finite(b['setup']['total_s'])
        assert b['setup']['total_s'] >= b['setup']['disturbance_table_s']
        assert b['scalar_runs_timed'] <= b['runs']
    for key in ('experiment_record', 'experiment_no_record'):
        e = data[key]
        assert len(e['controllers']) == 5
        assert e['robot_steps_full'] == 5 * 100 * 27000
        assert all(_positive_finite(m['seconds']) for m in e['measured'])
        assert math.isfinite(e['extrapolated_full_s'])
    # a quick run (4 seeds, extrapolated) never claims the goal
    assert data['goal']['experiment_met_record'] is False
    assert data['goal']['experiment_met_no_record'] is False
    assert data['experiment_record']['full_s_method'] == 'extrapolated'
    assert data['profiles']
    assert {p['n'] for p in data['prototypes'] if 'step' in p['change']} == {100, 1000}
    for p in data['prototypes']:
        assert _positive_finite(p['core_us']) and _positive_finite(p['prototype_us'])
        assert p['max_abs_diff'] < 1e-9, p  # a prototype must compute the same thing


def test_experiment_runs_cover_controllers() -> None:
    """One condition = 5 controllers x seeds, each seed once per controller."""
    from smc_tracker.core.references import condition1
    runs = bench_simulate.experiment_runs(3, condition1())
    assert len(runs) == 15
    kinds = {(r.params.controller, r.params.law) for r in runs}
    assert len(kinds) == 5
    assert sorted(r.disturbance.seed for r in runs) == sorted(list(range(3)) * 5)


def test_run_all_quick(tmp_path: Path) -> None:
    """The one-command runner runs a benchmark in its own process and writes a summary."""
    proc = subprocess.run([sys.executable, str(BENCH / 'run_all.py'), '--quick', '--only',
                           'control_step', '--out-dir', str(tmp_path)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert 'Control step cost' in proc.stdout
    summary = json.loads((tmp_path / 'run_all.json').read_text())
    assert [s['script'] for s in summary['benchmarks']] == ['bench_control_step.py']
    assert summary['benchmarks'][0]['returncode'] == 0
    _load(tmp_path, 'control_step')


def test_run_all_rejects_unknown(tmp_path: Path) -> None:
    """An unknown benchmark name is an error, not a silent success."""
    proc = subprocess.run([sys.executable, str(BENCH / 'run_all.py'), '--only', 'nope',
                           '--out-dir', str(tmp_path)],
                          capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 2
