"""
Benchmark: one population of ``smc-tracker tune`` at the batch size of the issue-14 goal.

The tune of the goal (condition2, circle, figure8 x 4 seeds x 20 s at 100 Hz,
one start) simulates 33 candidates (the default and a CMA-ES population of 32)
x 12 runs = 396 runs in one ``simulate`` call per population, then scores
them. This times, in one process: the population's ``BatchEvaluator.evaluate``
(simulation and terms apart), ``simulate`` alone (robot-steps per second at the
tune's batch size), and with ``--delays`` the batch with actuation delays as
extra scenarios; ``--profile`` adds a cProfile of one population (the top
functions by own time). The load average is recorded before and after.

Run: ``python bench/bench_tune_batch.py [--repeats N] [--delays 0 1] [--profile] [--quick]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time
from typing import Any

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_tune_batch
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.tuning import setup as tune  # noqa: E402
from smc_tracker.tuning.batch import BatchEvaluator, Scenario  # noqa: E402
from smc_tracker.tuning.objective import Weights  # noqa: E402
from smc_tracker.tuning.space import build_space  # noqa: E402

NAME = 'tune_batch'


def population(n: int = 32, seed: int = 0) -> list[ControllerParams]:
    """Return the default gains and ``n`` candidates around them (sigma 0.2, unit cube)."""
    base = ControllerParams(dt=0.01)
    space = build_space('smc', 'proposed', None, {})
    rng = np.random.default_rng(seed)
    x0 = space.encode(base)
    return [base] + [base.with_(**space.decode(np.clip(x0 + 0.2 * rng.standard_normal(len(x0)),
                                                       0.0, 1.0))) for _ in range(n)]


def evaluator(duration: float, seeds: int, delays: tuple[int, ...]) -> BatchEvaluator:
    """Return the evaluator of the goal's tune (condition2, circle, figure8)."""
    cases = tuple(tune.trajectory_case(n, '--trajectory', duration)
                  for n in ('condition2', 'circle', 'figure8'))
    sc = Scenario(cases, tuple(range(seeds)), ((0.0, 0.0, 0.0),), DisturbanceParams(), 0.01,
                  delays)
    return BatchEvaluator(sc, Weights())


def run(quick: bool = False, repeats: int = 3, delays: tuple[int, ...] = (0,),
        profile: bool = False, out_dir: Path | None = None) -> dict[str, Any]:
    """Time ``repeats`` populations; write ``<out_dir>/tune_batch.json``; returns its data."""
    duration = 2.0 if quick else 20.0
    ev = evaluator(duration, 1 if quick else 4, delays)
    pop = population(4 if quick else 32)
    load_before = list(os.getloadavg())
    rows = []
    for _ in range(max(1, repeats)):
        s0, r0 = ev.sim_seconds, ev.robot_steps
        t0 = time.perf_counter()
        ev.evaluate(pop)
        t1 = time.perf_counter()
        sim = ev.sim_seconds - s0
        rows.append({'evaluate_s': t1 - t0, 'simulate_s': sim, 'terms_s': t1 - t0 - sim,
                     'robot_steps': ev.robot_steps - r0,
                     'load_1min': round(os.getloadavg()[0], 2)})
    best = min(rows, key=lambda r: r['evaluate_s'])
    data: dict[str, Any] = {
        'settings': {'candidates': len(pop), 'runs': len(pop) * ev.scenario.runs_per_candidate,
                     'steps': ev.k_steps, 'dt_s': 0.01, 'delays': list(delays),
                     'repeats': repeats},
        'populations': rows,
        'best_evaluate_s': best['evaluate_s'],
        'best_simulate_s': min(r['simulate_s'] for r in rows),
        'throughput_robot_steps_per_s': best['robot_steps'] / min(r['simulate_s'] for r in rows),
        'projected_1000_evaluations_s': best['evaluate_s'] * 1000.0 / 32.0,
        'batching': ev.batching,
        'load_average_before': [round(x, 2) for x in load_before],
        'load_average_after': [round(x, 2) for x in os.getloadavg()],
    }
    if profile:
        data['profile_top'] = common.profile_top(lambda: ev.evaluate(pop), top=20)
    common.write_json(NAME, data, out_dir)
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--repeats', type=int, default=3, help='populations timed (default 3)')
    ap.add_argument('--delays', type=int, nargs='+', default=[0], help='actuation delays')
    ap.add_argument('--profile', action='store_true', help='cProfile one more population')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    a = ap.parse_args(argv)
    d = run(a.quick, a.repeats, tuple(a.delays), a.profile, a.out_dir)
    s = d['settings']
    print(f'{s["runs"]} runs x {s["steps"]} steps (delays {s["delays"]}): best population '
          f'{d["best_evaluate_s"]:.2f} s (simulate {d["best_simulate_s"]:.2f} s, '
          f'{d["throughput_robot_steps_per_s"]:.3g} robot-steps/s); 1,000 evaluations ~ '
          f'{d["projected_1000_evaluations_s"]:.0f} s; load {d["load_average_before"]} -> '
          f'{d["load_average_after"]}')
    for r in d.get('profile_top', [])[:12]:
        print(r)
    return 0


if __name__ == '__main__':
    sys.exit(main())
