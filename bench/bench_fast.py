"""
Benchmark: the compiled kernel (``core.fast.simulate_fast``, numba) against the numpy path.

Both in one process, timed alternately (numpy, kernel, numpy, ...), best of
``--repeats``:

1. The 10,000-run figure of docs/performance.md and docs/tuning.md
   (``bench_simulate.bench_batch(10000, condition2(), 0.1, 0.2, ...)``): the
   same runs (``make_runs(10000, condition2(), seed=10000)``, smc/proposed,
   1 ms, ``record=False``) at 100 and 200 steps. Rates in robot-steps/s:
   end to end N K2 / T2; loop only N K2 / (T2 - setup), the setup being the
   reference and disturbance tables both paths build alike (the kernel
   then adds only its parameter table); marginal N (K2 - K1) / (T2 - T1).
2. The tune's population batch (``bench_tune_batch``: 33 candidates x
   condition2, circle, figure8 x 4 seeds, 20 s at 100 Hz = 396 runs x 2,000
   steps, the tune's recorded signals, one call on the multiplexed
   reference).
3. The JIT compile time apart: the first call of the process, with a fresh
   numba cache directory (every function compiled), then the first call of
   a new process that loads that cache.
4. Why: the step-loop rate of each law at 10,000 runs (200 steps, the
   tables built outside the timing, process CPU time), and the cost per
   call of the math functions the laws use, numba (libm, what the kernel
   calls) against numpy's (SIMD where numpy has it).

Also the largest difference between the two results of each timed batch
(numpy dispatching as it does here; test_fast_kernel states the agreement).

Run: ``python bench/bench_fast.py [--repeats N] [--quick] [--out-dir DIR]``;
writes ``bench/results/fast.json``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable

# a fresh cache directory before numba is imported: the first call compiles everything
CACHE_DIR = os.environ.setdefault('NUMBA_CACHE_DIR', tempfile.mkdtemp(prefix='smc_fast_'))

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    import bench_simulate  # type: ignore[import-not-found]
    import bench_tune_batch  # type: ignore[import-not-found]
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_fast
    from bench import bench_simulate, bench_tune_batch, common

import numpy as np  # noqa: E402

from smc_tracker.core import fast  # noqa: E402
from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.references import condition2  # noqa: E402
from smc_tracker.core.simulate import (  # noqa: E402
    _disturbance_table, _simulate_group, RunSpec, SIGNALS, SimResult, simulate)
from smc_tracker.tuning.batch import MultiplexedTrajectory, RECORDED  # noqa: E402

NAME = 'fast'
GOAL_RATE = 1e7   # robot-steps/s at 10,000 runs: the goal of the compiled kernel


CPU_TIMES: list[tuple[float, float]] = []   # (numpy, kernel) CPU seconds of each pair


def _interleaved(fa: Callable[[], Any], fb: Callable[[], Any],
                 repeats: int) -> tuple[list[float], list[float]]:
    """
    Wall seconds of ``fa`` and ``fb`` per call, alternately, ``repeats`` rounds.

    The process CPU seconds of the same calls go to :data:`CPU_TIMES` (best
    pair per round) and :func:`_interleaved_cpu` returns them: on a loaded
    machine at nice 19 the wall time includes waiting for a core.
    """
    ta, tb, ca, cb = [], [], [], []
    for _ in range(max(1, repeats)):
        for f, out, cpu in ((fa, ta, ca), (fb, tb, cb)):
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            out.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    CPU_TIMES.append((min(ca), min(cb)))
    return ta, tb


def _last_cpu() -> tuple[float, float]:
    """Best CPU seconds (numpy, kernel) of the last :func:`_interleaved` call."""
    return CPU_TIMES[-1]


def max_diff(a: SimResult, b: SimResult) -> float:
    """Largest |a - b| over the states and signals where both are finite."""
    out = 0.0
    for x, y in [(a.state, b.state), *[(a.signals[k], b.signals[k]) for k in a.signals]]:
        fin = np.isfinite(x) & np.isfinite(y)
        out = max(out, float(np.max(np.abs(x[fin] - y[fin]), initial=0.0)))
    return out


def compile_seconds() -> dict[str, Any]:
    """First call (compiles into the fresh cache), a second call, and a new process's first."""
    tr = condition2()
    runs = [RunSpec()]
    t0 = time.perf_counter()
    fast.simulate_fast(tr, runs, 0.002)
    t1 = time.perf_counter()
    fast.simulate_fast(tr, runs, 0.002)
    t2 = time.perf_counter()
    code = ('import time; t0 = time.perf_counter(); from smc_tracker.core import fast; '
            'from smc_tracker.core.references import condition2; '
            'from smc_tracker.core.simulate import RunSpec; t1 = time.perf_counter(); '
            'fast.simulate_fast(condition2(), [RunSpec()], 0.002); '
            'print(t1 - t0, time.perf_counter() - t1)')
    env = dict(os.environ, NUMBA_CACHE_DIR=CACHE_DIR,
               PYTHONPATH=str(common.REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       env=env, cwd=common.REPO, timeout=600, check=True)
    imp, first = (float(v) for v in p.stdout.split())
    return {'first_call_fresh_cache_s': t1 - t0, 'second_call_s': t2 - t1,
            'new_process_import_s': imp, 'new_process_first_call_cached_s': first,
            'cache_dir': 'a fresh temporary directory (NUMBA_CACHE_DIR)'
            if 'smc_fast_' in CACHE_DIR else CACHE_DIR}


def bench_10000(n: int, d1: float, d2: float, repeats: int) -> dict[str, Any]:
    """Numpy and kernel on bench_simulate's batch: end to end, loop only, marginal."""
    tr = condition2()
    runs = bench_simulate.make_runs(n, tr, seed=n)
    dt = 0.001
    k1, k2 = int(round(d1 / dt)), int(round(d2 / dt))
    with np.errstate(all='ignore'):
        a1, b1 = _interleaved(lambda: simulate(tr, runs, d1, record=False),
                              lambda: fast.simulate_fast(tr, runs, d1, record=False), repeats)
        ca1, cb1 = _last_cpu()
        a2, b2 = _interleaved(lambda: simulate(tr, runs, d2, record=False),
                              lambda: fast.simulate_fast(tr, runs, d2, record=False), repeats)
        ca2, cb2 = _last_cpu()
        setups = [bench_simulate.setup_seconds(tr, runs, d2, dt) for _ in range(max(1, repeats))]
        diff = max_diff(simulate(tr, runs, d2), fast.simulate_fast(tr, runs, d2))
    setup = min(setups, key=lambda s: s['total_s'])
    shared = setup['reference_table_s'] + setup['disturbance_table_s']

    def rates(t1: float, t2: float, own_setup: float) -> dict[str, float]:
        return {'s_short': t1, 's_long': t2, 'end_to_end': n * k2 / t2,
                'loop_only': n * k2 / (t2 - own_setup) if t2 > own_setup else math.nan,
                'marginal': n * (k2 - k1) / (t2 - t1) if t2 > t1 else math.nan}

    num = rates(min(a1), min(a2), setup['total_s'])
    ker = rates(min(b1), min(b2), shared)
    num_cpu = rates(ca1, ca2, setup['total_s'])
    ker_cpu = rates(cb1, cb2, shared)
    return {'runs': n, 'steps_short': k1, 'steps_long': k2, 'dt_s': dt,
            'controller': 'smc/proposed', 'record': False,
            'numpy': num, 'kernel': ker,
            'ratio': {k: ker[k] / num[k] for k in ('end_to_end', 'loop_only', 'marginal')},
            'cpu_time': {'numpy': num_cpu, 'kernel': ker_cpu,
                         'ratio': {k: ker_cpu[k] / num_cpu[k]
                                   for k in ('end_to_end', 'loop_only', 'marginal')}},
            'setup_numpy_s': setup, 'setup_shared_s': shared,
            'all_s': {'numpy_short': a1, 'numpy_long': a2, 'kernel_short': b1,
                      'kernel_long': b2},
            'max_abs_diff_recorded_long': diff,
            'goal_met_kernel': {k: ker[k] >= GOAL_RATE
                                for k in ('end_to_end', 'loop_only', 'marginal')}}


def bench_laws(n: int, d: float, repeats: int) -> list[dict[str, Any]]:
    """
    Step-loop rates per law at ``n`` runs: the group loops alone (process CPU time).

    The reference and disturbance tables are built once, outside the timing
    (they are the same for both paths and cost more than the kernel's loop
    at 10,000 runs); timed are ``simulate._simulate_group`` (numpy, with its
    parameter stacking) and ``fast._group`` (the kernel, with its parameter
    table), ``record=False``.
    """
    tr = condition2()
    dt = 0.001
    k = int(round(d / dt))
    t = np.arange(k + 1) * dt
    refs = np.array([tuple(tr.sample(float(tk))) for tk in t])
    rows = []
    for ctrl, law in (('smc', 'sign'), ('smc', 'power'), ('smc', 'proposed'),
                      ('kanayama', 'proposed')):
        runs = bench_simulate.make_runs(n, tr, seed=n,
                                        params=ControllerParams(controller=ctrl, law=law))
        dist = _disturbance_table(runs, k, dt)
        idx = list(range(n))
        state, div = np.empty((n, 1, 5)), np.full(n, np.nan)
        sig_pos = np.full(len(SIGNALS), -1, dtype=np.int64)
        ref_g = np.ascontiguousarray(refs[:, :, None])

        def numpy_loop() -> None:
            _simulate_group(runs, idx, refs, dist, dt, k, 'numpy', False, False, state, {},
                            div)

        def kernel_loop() -> None:
            fast._group(runs, np.asarray(idx), ref_g, dist, dt, False, False, sig_pos, 0)

        with np.errstate(all='ignore'):
            _interleaved(numpy_loop, kernel_loop, repeats)
        ca, cb = _last_cpu()
        rows.append({'controller': ctrl, 'law': law if ctrl == 'smc' else '-', 'runs': n,
                     'steps': k, 'numpy_loop': n * k / ca, 'kernel_loop': n * k / cb,
                     'ratio': ca / cb})
    return rows


def _math_loop(x: Any, which: int) -> float:
    s = 0.0
    for i in range(x.size):
        a = x[i]
        if which == 0:
            s += a ** 0.3
        elif which == 1:
            s += np.exp(-a)
        elif which == 2:
            s += np.arctan2(a, 1.3 - a)
        elif which == 3:
            s += np.sin(a * 7.0)
        else:
            s += a * 1.0001
    return s


def bench_math(size: int) -> list[dict[str, Any]]:
    """Nanoseconds per element: numba's scalar libm calls against numpy's ufuncs."""
    loop = fast.numba.njit(_math_loop)
    x = np.random.default_rng(0).uniform(0.0, 3.0, size)
    cases = (('power (x^0.3)', lambda: np.power(x, 0.3)), ('exp', lambda: np.exp(-x)),
             ('arctan2', lambda: np.arctan2(x, 1.3 - x)), ('sin', lambda: np.sin(x * 7.0)),
             ('multiply', lambda: x * 1.0001))
    rows = []
    for which, (name, f) in enumerate(cases):
        loop(x[:10], which)
        tk = min(_timed(lambda: loop(x, which)) for _ in range(3))
        tn = min(_timed(f) for _ in range(3))
        rows.append({'function': name, 'numba_libm_ns': tk / size * 1e9,
                     'numpy_ns': tn / size * 1e9})
    return rows


def _timed(f: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def bench_tune(duration: float, seeds: int, candidates: int, repeats: int) -> dict[str, Any]:
    """One tune population: simulate (numpy) against simulate_fast, same multiplexed batch."""
    ev = bench_tune_batch.evaluator(duration, seeds, (0,))
    pop = bench_tune_batch.population(candidates)
    runs, index = ev._runs(pop)
    dt = ev.scenario.dt
    traj = MultiplexedTrajectory(ev.tables, index, dt)
    dur = ev.k_steps * dt
    with np.errstate(all='ignore'):
        ta, tb = _interleaved(lambda: simulate(traj, runs, dur, dt=dt, signals=RECORDED),
                              lambda: fast.simulate_fast(traj, runs, dur, dt=dt,
                                                         signals=RECORDED), repeats)
        cpu_a, cpu_b = _last_cpu()
        diff = max_diff(simulate(traj, runs, dur, dt=dt, signals=RECORDED),
                        fast.simulate_fast(traj, runs, dur, dt=dt, signals=RECORDED))
    steps = len(runs) * ev.k_steps
    return {'candidates': len(pop), 'runs': len(runs), 'steps': ev.k_steps, 'dt_s': dt,
            'signals': list(RECORDED), 'numpy_s': min(ta), 'kernel_s': min(tb),
            'numpy_rate': steps / min(ta), 'kernel_rate': steps / min(tb),
            'ratio': min(ta) / min(tb), 'all_s': {'numpy': ta, 'kernel': tb},
            'cpu_s': {'numpy': cpu_a, 'kernel': cpu_b, 'ratio': cpu_a / cpu_b},
            'max_abs_diff': diff}


def run(quick: bool = False, repeats: int = 3, out_dir: Path | None = None) -> dict[str, Any]:
    """Run the three parts; write ``fast.json``; return its data."""
    if not fast.available():
        msg = "numba is not installed: pip install -e '.[fast]'"
        raise SystemExit(msg)
    load_before = [round(x, 2) for x in os.getloadavg()]
    t0 = time.perf_counter()
    comp = compile_seconds()
    if quick:
        big = bench_10000(200, 0.005, 0.01, 1)
        tune = bench_tune(0.5, 1, 2, 1)
        laws = bench_laws(200, 0.01, 1)
        math_rows = bench_math(10000)
    else:
        big = bench_10000(10000, 0.1, 0.2, repeats)
        tune = bench_tune(20.0, 4, 32, repeats)
        laws = bench_laws(10000, 0.2, 2)
        math_rows = bench_math(2_000_000)
    data = {'settings': {'repeats_best_of': repeats, 'quick': quick, 'numba': _numba_version(),
                         'threads': 1, 'goal_rate_at_10000_runs': GOAL_RATE},
            'compile': comp, 'batch_10000': big, 'tune_population': tune,
            'laws_loop': laws, 'math_ns_per_element': math_rows,
            'load_average_before': load_before,
            'load_average_after': [round(x, 2) for x in os.getloadavg()],
            'wall_s': time.perf_counter() - t0}
    path = common.write_json(NAME, data, out_dir)
    print_report(data)
    print(f'wrote {path}')
    return data


def _numba_version() -> str:
    return str(fast.numba.__version__)


def print_report(data: dict[str, Any]) -> None:
    """Print the tables of a result dict."""
    b = data['batch_10000']
    print(f"\n## {b['runs']} runs x {b['steps_long']} steps (smc/proposed, 1 ms, record=False)")
    rows = [[name, b[key]['end_to_end'], b[key]['loop_only'], b[key]['marginal'],
             b[key]['s_long']] for name, key in (('numpy', 'numpy'), ('kernel', 'kernel'))]
    rows.append(['kernel / numpy', b['ratio']['end_to_end'], b['ratio']['loop_only'],
                 b['ratio']['marginal'], ''])
    cp = b['cpu_time']
    rows += [[f'{key} (CPU time)', cp[key]['end_to_end'], cp[key]['loop_only'],
              cp[key]['marginal'], cp[key]['s_long']] for key in ('numpy', 'kernel')]
    rows.append(['kernel / numpy (CPU time)', cp['ratio']['end_to_end'],
                 cp['ratio']['loop_only'], cp['ratio']['marginal'], ''])
    print(common.table(['path', 'end to end steps/s', 'loop only steps/s', 'marginal steps/s',
                        f"s ({b['steps_long']} steps)"], rows, nd=2))
    print(f"setup shared by both (reference + disturbance tables): {b['setup_shared_s']:.3f} s; "
          f"max |numpy - kernel| (recorded, {b['steps_long']} steps): "
          f"{b['max_abs_diff_recorded_long']:.2e}")
    t = data['tune_population']
    print(f"\n## tune population: {t['candidates']} candidates, {t['runs']} runs x {t['steps']} "
          f"steps ({t['dt_s']} s), recorded signals")
    print(common.table(['path', 's', 'robot-steps/s'],
                       [['numpy', t['numpy_s'], t['numpy_rate']],
                        ['kernel', t['kernel_s'], t['kernel_rate']],
                        ['ratio', t['ratio'], ''],
                        ['ratio (CPU time)', t['cpu_s']['ratio'], '']], nd=3))
    print(f"max |numpy - kernel|: {t['max_abs_diff']:.2e}")
    print('\n## step loop alone, robot-steps/s per law (record=False, process CPU time)')
    print(common.table(['controller', 'law', 'runs', 'steps', 'numpy', 'kernel',
                        'kernel / numpy'],
                       [[r['controller'], r['law'], r['runs'], r['steps'], r['numpy_loop'],
                         r['kernel_loop'], r['ratio']] for r in data['laws_loop']], nd=2))
    print('\n## ns per element: numba (scalar libm, the kernel) and numpy')
    print(common.table(['function', 'numba (libm)', 'numpy'],
                       [[r['function'], r['numba_libm_ns'], r['numpy_ns']]
                        for r in data['math_ns_per_element']], nd=1))
    c = data['compile']
    print(f"\nJIT compile (first call, fresh cache): {c['first_call_fresh_cache_s']:.2f} s; "
          f"new process, cached: import {c['new_process_import_s']:.2f} s + first call "
          f"{c['new_process_first_call_cached_s']:.2f} s; load {data['load_average_before']} "
          f"-> {data['load_average_after']}")


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--repeats', type=int, default=3, help='best of N (default 3)')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    a = ap.parse_args(argv)
    run(a.quick, a.repeats, a.out_dir)
    return 0


if __name__ == '__main__':
    sys.exit(main())
