"""
Benchmark: the batch figure, the numpy backend at 10,000 runs, and a candidate beside it.

The numpy path (``simulate(..., backend='numpy')``) runs the control law of
:mod:`smc_tracker.core.controllers` through the ``ops`` backend on arrays.
A compiled backend earns its place in the package only if, on the same
machine and in the same process, it reaches ``GOAL_RATE`` robot-steps/s on
the 10,000-run batch and at least ``GOAL_RATIO`` times the numpy rate.

Measured (best of ``--repeats``, numpy and the candidate alternated):

1. The 10,000-run batch of docs/performance.md
   (``bench_simulate.make_runs(10000, condition2(), seed=10000)``: smc/proposed,
   1 ms, ``record=False``) at 100 and 200 steps. Rates in robot-steps/s:
   end to end N K2 / T2; loop only N K2 / (T2 - setup), the setup being the
   reference and disturbance tables (``simulate.shared_tables``, which every
   path builds alike); marginal N (K2 - K1) / (T2 - T1). Wall and process CPU
   time, each against the setup on the same clock (on a loaded machine the
   wall time includes waiting for a core).
2. A tune's population (``bench_tune_batch``: 33 candidates x condition2,
   circle, figure8 x 4 seeds, 20 s at 100 Hz = 396 runs x 2,000 steps, the
   tune's recorded signals, one call on the multiplexed reference).

``--candidate MODULE:FUNCTION`` names a function with the signature of
:func:`~smc_tracker.core.simulate.simulate` without ``backend`` (for
example a compiled kernel under evaluation); without it only numpy is
timed. The largest difference between the two results of each batch is
recorded beside the rates.

Run: ``python bench/bench_batch.py [--repeats N] [--quick] [--candidate M:F]
[--name NAME] [--out-dir DIR]``; writes ``bench/results/<NAME>.json``
(default ``batch``).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    import bench_simulate  # type: ignore[import-not-found]
    import bench_tune_batch  # type: ignore[import-not-found]
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_batch
    from bench import bench_simulate, bench_tune_batch, common

import numpy as np  # noqa: E402

from smc_tracker.core.references import condition2  # noqa: E402
from smc_tracker.core.simulate import shared_tables, SimResult, simulate  # noqa: E402
from smc_tracker.tuning.batch import MultiplexedTrajectory, RECORDED  # noqa: E402

GOAL_RATE = 1e7    # robot-steps/s on the 10,000-run batch
GOAL_RATIO = 3.0   # candidate / numpy, side by side
KINDS = ('end_to_end', 'loop_only', 'marginal')

Sim = Callable[..., SimResult]


def load_candidate(spec: str) -> Sim:
    """Return the function ``MODULE:FUNCTION`` names (SystemExit naming what is missing)."""
    mod_name, _, fn_name = spec.partition(':')
    if not mod_name or not fn_name:
        raise SystemExit(f'--candidate must be MODULE:FUNCTION, got {spec!r}')
    try:
        fn = getattr(importlib.import_module(mod_name), fn_name)
    except (ImportError, AttributeError) as exc:
        raise SystemExit(f'--candidate {spec!r}: {exc}') from exc
    return fn  # type: ignore[no-any-return]


def _numpy(*args: Any, **kw: Any) -> SimResult:
    return simulate(*args, backend='numpy', **kw)


def timed_rounds(paths: dict[str, Sim], call: Callable[[Sim], Any],
                 repeats: int) -> dict[str, dict[str, float]]:
    """Best wall and CPU seconds of ``call(path)`` per path, the paths alternated each round."""
    out = {k: {'wall_s': math.inf, 'cpu_s': math.inf} for k in paths}
    for _ in range(max(1, repeats)):
        for name, fn in paths.items():
            c0, t0 = time.process_time(), time.perf_counter()
            call(fn)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            out[name]['wall_s'] = min(out[name]['wall_s'], wall)
            out[name]['cpu_s'] = min(out[name]['cpu_s'], cpu)
    return out


def max_diff(a: SimResult, b: SimResult) -> float:
    """Largest |a - b| over the states and signals where both are finite."""
    out = 0.0
    for x, y in [(a.state, b.state), *[(a.signals[k], b.signals[k]) for k in a.signals]]:
        fin = np.isfinite(x) & np.isfinite(y)
        out = max(out, float(np.max(np.abs(x[fin] - y[fin]), initial=0.0)))
    return out


def bench_big(paths: dict[str, Sim], n: int, d1: float, d2: float,
              repeats: int) -> dict[str, Any]:
    """Every path on bench_simulate's batch of ``n`` runs: end to end, loop only, marginal."""
    tr = condition2()
    runs = bench_simulate.make_runs(n, tr, seed=n)
    dt = 0.001
    k1, k2 = int(round(d1 / dt)), int(round(d2 / dt))
    with np.errstate(all='ignore'):
        short = timed_rounds(paths, lambda f: f(tr, runs, d1, record=False), repeats)
        long_ = timed_rounds(paths, lambda f: f(tr, runs, d2, record=False), repeats)
        setup = timed_rounds({'tables': shared_tables},
                             lambda f: f(tr, runs, d2, dt, False), repeats)['tables']
        results = {name: f(tr, runs, d2) for name, f in paths.items()}
    out: dict[str, Any] = {'runs': n, 'steps_short': k1, 'steps_long': k2, 'dt_s': dt,
                           'controller': 'smc/proposed', 'record': False,
                           'setup_tables': setup}
    for name in paths:
        row: dict[str, Any] = {}
        for clock in ('wall_s', 'cpu_s'):
            t1, t2, t0 = short[name][clock], long_[name][clock], setup[clock]
            row[clock.replace('_s', '')] = {
                's_short': t1, 's_long': t2, 'end_to_end': n * k2 / t2,
                'loop_only': n * k2 / (t2 - t0) if t2 > t0 else math.nan,
                'marginal': n * (k2 - k1) / (t2 - t1) if t2 > t1 else math.nan}
        out[name] = row
    cand = [k for k in paths if k != 'numpy']
    if cand:
        c = cand[0]
        out['ratio'] = {clock: {k: out[c][clock][k] / out['numpy'][clock][k] for k in KINDS}
                        for clock in ('wall', 'cpu')}
        out['max_abs_diff_recorded_long'] = max_diff(results['numpy'], results[c])
        # on either clock: the CPU time leaves out the waiting for a core of a loaded machine
        out['earns_its_keep'] = {
            clock: {k: bool(out[c][clock][k] >= GOAL_RATE
                            and out['ratio'][clock][k] >= GOAL_RATIO) for k in KINDS}
            for clock in ('wall', 'cpu')}
    out['goal_rate_met'] = {name: {clock: {k: bool(out[name][clock][k] >= GOAL_RATE)
                                           for k in KINDS} for clock in ('wall', 'cpu')}
                            for name in paths}
    return out


def bench_tune(paths: dict[str, Sim], duration: float, seeds: int, candidates: int,
               repeats: int) -> dict[str, Any]:
    """Every path on one tune population (the multiplexed reference, the recorded signals)."""
    ev = bench_tune_batch.evaluator(duration, seeds, (0,))
    pop = bench_tune_batch.population(candidates)
    runs, index = ev._runs(pop)
    dt = ev.scenario.dt
    traj = MultiplexedTrajectory(ev.tables, index, dt)
    dur = ev.k_steps * dt
    with np.errstate(all='ignore'):
        times = timed_rounds(paths, lambda f: f(traj, runs, dur, dt=dt, signals=RECORDED),
                             repeats)
        results = {name: f(traj, runs, dur, dt=dt, signals=RECORDED)
                   for name, f in paths.items()}
    steps = len(runs) * ev.k_steps
    out: dict[str, Any] = {'candidates': len(pop), 'runs': len(runs), 'steps': ev.k_steps,
                           'dt_s': dt, 'signals': list(RECORDED)}
    for name in paths:
        out[name] = {**times[name], 'rate_wall': steps / times[name]['wall_s'],
                     'rate_cpu': steps / times[name]['cpu_s']}
    cand = [k for k in paths if k != 'numpy']
    if cand:
        c = cand[0]
        out['ratio'] = {'wall': times['numpy']['wall_s'] / times[c]['wall_s'],
                        'cpu': times['numpy']['cpu_s'] / times[c]['cpu_s']}
        out['max_abs_diff'] = max_diff(results['numpy'], results[c])
    return out


def run(quick: bool = False, repeats: int = 3, candidate: str | None = None,
        name: str = 'batch', out_dir: Path | None = None) -> dict[str, Any]:
    """Run both parts; write ``<name>.json``; return its data."""
    paths: dict[str, Sim] = {'numpy': _numpy}
    if candidate:
        paths['candidate'] = load_candidate(candidate)
        # compile (or warm up) outside the timing
        with np.errstate(all='ignore'):
            paths['candidate'](condition2(), bench_simulate.make_runs(4, condition2(), seed=4),
                               0.002, record=False)
    load_before = [round(x, 2) for x in os.getloadavg()]
    t0 = time.perf_counter()
    if quick:
        big = bench_big(paths, 200, 0.005, 0.01, 1)
        tune = bench_tune(paths, 0.5, 1, 2, 1)
    else:
        big = bench_big(paths, 10000, 0.1, 0.2, repeats)
        tune = bench_tune(paths, 20.0, 4, 32, repeats)
    data = {'settings': {'repeats_best_of': repeats, 'quick': quick, 'candidate': candidate,
                         'threads': 1, 'goal_rate': GOAL_RATE, 'goal_ratio': GOAL_RATIO},
            'batch_10000': big, 'tune_population': tune,
            'load_average_before': load_before,
            'load_average_after': [round(x, 2) for x in os.getloadavg()],
            'wall_s': time.perf_counter() - t0}
    path = common.write_json(name, data, out_dir)
    print_report(data)
    print(f'wrote {path}')
    return data


def print_report(data: dict[str, Any]) -> None:
    """Print the tables of a result dict."""
    b = data['batch_10000']
    names = [k for k in ('numpy', 'candidate') if k in b]
    print(f"\n## {b['runs']} runs x {b['steps_long']} steps (smc/proposed, 1 ms, record=False)")
    rows = []
    for clock in ('wall', 'cpu'):
        for nm in names:
            r = b[nm][clock]
            rows.append([f'{nm} ({clock})', r['end_to_end'], r['loop_only'], r['marginal'],
                         r['s_long']])
        if 'ratio' in b:
            q = b['ratio'][clock]
            rows.append([f'candidate / numpy ({clock})', q['end_to_end'], q['loop_only'],
                         q['marginal'], ''])
    print(common.table(['path', 'end to end steps/s', 'loop only steps/s', 'marginal steps/s',
                        f"s ({b['steps_long']} steps)"], rows, nd=2))
    print(f"tables (reference + disturbance): {b['setup_tables']['wall_s']:.3f} s wall, "
          f"{b['setup_tables']['cpu_s']:.3f} s CPU")
    if 'ratio' in b:
        print(f"max |numpy - candidate| (recorded): {b['max_abs_diff_recorded_long']:.2e}; "
              f"earns its keep: {b['earns_its_keep']}")
    t = data['tune_population']
    print(f"\n## tune population: {t['candidates']} candidates, {t['runs']} runs x {t['steps']} "
          f"steps ({t['dt_s']} s), recorded signals")
    rows = [[nm, t[nm]['wall_s'], t[nm]['rate_wall'], t[nm]['cpu_s']] for nm in names]
    if 'ratio' in t:
        rows.append(['numpy / candidate (time)', t['ratio']['wall'], '', t['ratio']['cpu']])
    print(common.table(['path', 'wall s', 'robot-steps/s (wall)', 'CPU s'], rows, nd=3))
    print(f"load {data['load_average_before']} -> {data['load_average_after']}")


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--repeats', type=int, default=3, help='best of N (default 3)')
    ap.add_argument('--candidate', default=None,
                    help='MODULE:FUNCTION, a simulate-like function timed beside numpy')
    ap.add_argument('--name', default='batch', help='results file name (default batch)')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    a = ap.parse_args(argv)
    run(a.quick, a.repeats, a.candidate, a.name, a.out_dir)
    return 0


if __name__ == '__main__':
    sys.exit(main())
