"""
Benchmark: time and memory of the plan timing (``core.path_timing.time_plan``) against the poses.

A meandering path (poses 0.02 m apart, no headings) of 1,000, 10,000 and
100,000 poses is timed with the default ``PlanLimits`` and no point limit,
with and without smoothing: the best wall time and CPU time of a few calls,
and the peak of the memory allocated during one call (tracemalloc, a
separate call). The cost per pose at each size, as a ratio to the smallest
size in the same process, shows the scaling (1 = linear). The same 100,000
poses with ``max_points`` 100,000 (the default ``max_trajectory_points``)
are refused before the timing; that refusal is timed too. Goal: 100,000 poses in less
than 1 s and 100 MB. The goal is judged on the CPU time of the process (the
wall time is recorded beside it: on a machine shared with other work it
includes the time the process waited for a core, see the load average).

Run: ``python bench/bench_path_timing.py [--quick] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time
import tracemalloc
from typing import Any

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_path_timing
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.core.path_timing import PlanLimits, time_plan  # noqa: E402
from smc_tracker.errors import TrajectoryError  # noqa: E402

NAME = 'path_timing'
GOAL_S = 1.0          # [s] CPU time of 100,000 poses
GOAL_MB = 100.0       # [MB] peak allocation of 100,000 poses
STEP = 0.02           # [m] between the poses


def meander(n: int) -> list[tuple[float, float, float]]:
    """``n`` poses 0.02 m apart along x, y = 2 sin(x / 5) [m], no heading."""
    s = STEP * np.arange(n)
    return list(zip(s.tolist(), (2.0 * np.sin(s / 5.0)).tolist(), [math.nan] * n))


def measure(poses: list[tuple[float, float, float]], lim: PlanLimits, repeats: int,
            max_points: int = 0) -> dict[str, Any]:
    """Best wall and CPU time [s] of ``repeats`` calls, the peak allocation [MB], the points."""
    walls, cpus = [], []
    points = 0
    refused = ''
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        try:
            points = len(time_plan(poses, lim, None, max_points).points)
        except TrajectoryError as exc:
            refused = str(exc)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    tracemalloc.start()
    try:
        try:
            time_plan(poses, lim, None, max_points)
        except TrajectoryError:
            pass
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return {'poses': len(poses), 'points': points, 'refused': refused,
            'wall_s': min(walls), 'cpu_s': min(cpus), 'peak_mb': peak / 1e6}


def run(quick: bool = False, repeats: int = 3, out_dir: Path | None = None) -> dict[str, Any]:
    """Measure every size and smoothing; write ``path_timing.json``."""
    sizes = (200, 2000) if quick else (1000, 10000, 100000)
    rows: list[dict[str, Any]] = []
    for smoothing in (0.0, 0.1):
        lim = PlanLimits(smoothing=smoothing)
        base: dict[str, Any] | None = None
        for n in sizes:
            row = measure(meander(n), lim, repeats)
            row['smoothing_m'] = smoothing
            if base is None:
                base = row
            scale = n / base['poses']
            row['cpu_per_pose_ratio'] = (row['cpu_s'] / scale) / base['cpu_s']
            row['peak_per_pose_ratio'] = (row['peak_mb'] / scale) / base['peak_mb']
            rows.append(row)
    big = meander(sizes[-1])
    refusal = measure(big, PlanLimits(), repeats, max_points=sizes[-1])
    refusal['max_points'] = sizes[-1]
    largest = [r for r in rows if r['poses'] == sizes[-1]]
    worst_wall = max(r['wall_s'] for r in largest)
    worst_cpu = max(r['cpu_s'] for r in largest)
    worst_peak = max(r['peak_mb'] for r in largest)
    data = {
        'goal': {'poses': sizes[-1], 'cpu_s_below': GOAL_S, 'peak_mb_below': GOAL_MB,
                 'worst_cpu_s': worst_cpu, 'worst_wall_s': worst_wall,
                 'worst_peak_mb': worst_peak, 'wall_also_below': bool(worst_wall < GOAL_S),
                 'met': bool(worst_cpu < GOAL_S and worst_peak < GOAL_MB)},
        'settings': {'pose_step_m': STEP, 'repeats': repeats, 'quick': quick,
                     'limits': 'PlanLimits() defaults, max_points 0 (no limit)'},
        'rows': rows,
        'refusal_at_max_points': refusal,
    }
    path = common.write_json(NAME, data, out_dir)
    print(common.table(['smoothing [m]', 'poses', 'points', 'wall [s]', 'cpu [s]', 'peak [MB]',
                        'cpu/pose ratio', 'peak/pose ratio'],
                       [[r['smoothing_m'], r['poses'], r['points'], r['wall_s'], r['cpu_s'],
                         r['peak_mb'], r['cpu_per_pose_ratio'], r['peak_per_pose_ratio']]
                        for r in rows], nd=3))
    print(f'refused at max_trajectory_points: {refusal["wall_s"]:.4f} s, '
          f'{refusal["peak_mb"]:.1f} MB ({refusal["refused"]})')
    print(f'goal met: {data["goal"]["met"]}; written {path.name}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--quick``, ``--repeats``, ``--out-dir``."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='small sizes (smoke test)')
    ap.add_argument('--repeats', type=int, default=3, help='calls per size (best is kept)')
    ap.add_argument('--out-dir', type=Path, default=None, help='results directory')
    a = ap.parse_args(argv)
    run(a.quick, a.repeats, a.out_dir)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
