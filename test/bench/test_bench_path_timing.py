"""Smoke test of bench/bench_path_timing.py: a tiny configuration, the JSON's shape."""

from __future__ import annotations

import importlib
from pathlib import Path
import sys

from bench_json import load_result

BENCH = Path(__file__).resolve().parents[2] / 'bench'
sys.path.insert(0, str(BENCH))
bench_path_timing = importlib.import_module('bench_path_timing')


def test_path_timing_quick(tmp_path: Path) -> None:
    bench_path_timing.run(quick=True, repeats=1, out_dir=tmp_path)
    data = load_result(tmp_path, 'path_timing')
    assert data['machine']['cpu_model'] and data['machine']['logical_cpus']
    assert len(data['rows']) == 4
    for r in data['rows']:
        assert r['points'] > r['poses'] and not r['refused']
        assert r['wall_s'] > 0.0 and r['cpu_s'] >= 0.0 and r['peak_mb'] > 0.0
    assert [r['cpu_per_pose_ratio'] for r in data['rows'][::2]] == [1.0, 1.0]
    assert 'max_trajectory_points' in data['refusal_at_max_points']['refused']
    assert isinstance(data['goal']['met'], bool)
