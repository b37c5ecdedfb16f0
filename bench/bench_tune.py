"""
Benchmark: the wall time and simulation throughput of ``smc-tracker tune``.

The tune of the goal: 3 trajectories (condition2, circle, figure8) x 4
disturbance seeds x 20 s at 100 Hz (dt = 0.01 s), one start on the reference,
a budget of 1,000 evaluations (candidates), the default population; goal:
under 180 s on this 2-core machine. Reported: the search's wall time, the
whole command's (with the final default-vs-tuned evaluation and the outputs),
the simulation throughput in robot-steps per second at the tune's batch size
and how the batch was made (one simulate call per population, or one per
trajectory), with the load average before and after.

Run: ``python bench/bench_tune.py [--quick] [--controller smc|kanayama]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_tune
    from bench import common

from smc_tracker.cli.main import build_parser  # noqa: E402
from smc_tracker.tuning.outputs import write_outputs  # noqa: E402
from smc_tracker.tuning.search import run_search  # noqa: E402
from smc_tracker.tuning.setup import build_setup  # noqa: E402

NAME = 'tune'
GOAL_SECONDS = 180.0   # [s] the 1,000-evaluation tune


def run(quick: bool = False, controller: str = 'smc', out_dir: Path | None = None,
        budget: int | None = None) -> dict[str, Any]:
    """Time one tune; write ``<out_dir>/tune.json``; returns its data."""
    duration = '2' if quick else '20'
    budget_n = budget if budget is not None else (8 if quick else 1000)
    with tempfile.TemporaryDirectory() as tmp:
        argv = ['tune', '--controller', controller, '--trajectory', 'condition2', 'circle',
                'figure8', '--duration', duration, '--dt', '0.01', '--seeds',
                '1' if quick else '4', '--budget', str(budget_n), '--seed', '0', '--quiet',
                '--out', str(Path(tmp) / 'out')]
        if quick:
            argv += ['--popsize', '4']
        args = build_parser().parse_args(argv)
        load_before = list(os.getloadavg())
        t0 = time.perf_counter()
        setup = build_setup(args, argv)
        res = run_search(setup, quiet=True)
        t_search = time.perf_counter() - t0
        write_outputs(setup, res)
        t_total = time.perf_counter() - t0
        load_after = list(os.getloadavg())
    rate = res.robot_steps / res.sim_seconds if res.sim_seconds > 0 else None
    data: dict[str, Any] = {
        'settings': {'controller': controller, 'trajectories': 3, 'seeds': len(setup.train.seeds),
                     'starts': len(setup.train.starts), 'duration_s': float(duration),
                     'dt_s': 0.01, 'budget_evaluations': budget_n, 'popsize': setup.popsize,
                     'argv': argv[:-1]},
        'evaluations': res.evaluations,
        'generations': res.generations,
        'search_seconds': t_search,
        'total_seconds': t_total,
        'simulate_seconds': res.sim_seconds,
        'robot_steps': res.robot_steps,
        'throughput_robot_steps_per_s': rate,
        'batch_size_runs': res.batch_size,
        'batching': res.batching,
        'objective_default_train': res.default.objective,
        'objective_best_train': res.best.objective,
        'load_average_before': [round(x, 2) for x in load_before],
        'load_average_after': [round(x, 2) for x in load_after],
        'goal': {'seconds': GOAL_SECONDS, 'met': (not quick) and t_total < GOAL_SECONDS},
    }
    common.write_json(NAME, data, out_dir)
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--controller', choices=('smc', 'kanayama'), default='smc')
    ap.add_argument('--budget', type=int, default=None, help='evaluations (default 1000)')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    a = ap.parse_args(argv)
    d = run(a.quick, a.controller, a.out_dir, a.budget)
    rate = d['throughput_robot_steps_per_s']
    print(f'{d["evaluations"]} evaluations: search {d["search_seconds"]:.1f} s, total '
          f'{d["total_seconds"]:.1f} s (goal < {GOAL_SECONDS:g} s: '
          f'{"met" if d["goal"]["met"] else "not met"}); simulate {rate:.3g} robot-steps/s '
          f'at batches of {d["batch_size_runs"]} runs ({d["batching"]}); load '
          f'{d["load_average_before"]} -> {d["load_average_after"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
