"""
Benchmark 1: cost of one ``core.controllers.control`` call on the float backend.

The states are realistic: they are sampled evenly from a simulated Condition 2
run (smc, proposed law, default disturbance) recorded with the scalar backend,
together with the reference and the aim-point memory at the same step. Every
controller / reaching-law pair is then timed on the same states, call by
call with ``perf_counter_ns``, in interleaved rounds (the order of the pairs
is shuffled each round) so that load from other processes spreads over all
pairs alike; the ratio to the Kanayama step is measured in the same process.

Run: ``python bench/bench_control_step.py [--quick] [--states N] [--rounds R]``.
"""

from __future__ import annotations

import argparse
import gc
from pathlib import Path
import random
import sys
import time
from typing import Any

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_control_step
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.core.controllers import (  # noqa: E402
    control, ControllerParams, CONTROLLERS, initial_memory, LAWS)
from smc_tracker.core.ops import NUMPY, SCALAR  # noqa: E402
from smc_tracker.core.references import condition2, Reference  # noqa: E402
from smc_tracker.core.simulate import RunSpec, simulate  # noqa: E402

GOAL_MEDIAN_US = 25.0
NAME = 'control_step'


def sample_states(n_states: int, duration: float, dt: float = 0.001
                  ) -> list[tuple[tuple[float, ...], Reference, float]]:
    """(robot, reference, memory) triples sampled evenly from a Condition 2 run."""
    prm = ControllerParams()
    spec = RunSpec(params=prm, initial_pose=(4.0, 2.0, 0.0))
    res = simulate(condition2(), [spec], duration, dt=dt, backend='scalar', record=True)
    run = res.run(0)
    k_steps = len(run.signal('d_dot'))
    ref_rows = [Reference(*row) for row in res.ref.tolist()]
    d = np.empty(k_steps + 1)
    d[0] = initial_memory(ref_rows[0], prm).d
    d[1:] = d[0] + dt * np.cumsum(run.signal('d_dot'))
    state = run.state
    ok = np.flatnonzero(np.all(np.isfinite(state[:k_steps]), axis=1))
    pick = ok[np.linspace(0, len(ok) - 1, min(n_states, len(ok))).astype(int)]
    return [(tuple(float(c) for c in state[k]), ref_rows[k], float(d[k])) for k in pick]


def configs() -> list[tuple[str, str]]:
    """Every (controller, law) pair; Kanayama has no reaching law (one entry)."""
    out = [(c, law) for c in CONTROLLERS if c != 'kanayama' for law in LAWS]
    out.append(('kanayama', '-'))
    return out


def _params(controller: str, law: str) -> ControllerParams:
    return ControllerParams(controller=controller, law=law if law != '-' else 'proposed')


def time_calls(states: list[tuple[Any, ...]], pairs: list[tuple[str, str]], rounds: int,
               seed: int = 0) -> dict[tuple[str, str], np.ndarray]:
    """Per-call durations [ns] of ``control`` for every pair, interleaved in rounds."""
    pc = time.perf_counter_ns
    prms = {p: _params(*p) for p in pairs}
    out: dict[tuple[str, str], list[np.ndarray]] = {p: [] for p in pairs}
    rng = random.Random(seed)
    order = list(pairs)
    for _ in range(rounds):
        rng.shuffle(order)
        for p in order:
            prm = prms[p]
            buf = np.empty(len(states))
            for i, (robot, ref, mem) in enumerate(states):
                t0 = pc()
                control(robot, ref, mem, prm, SCALAR)
                t1 = pc()
                buf[i] = t1 - t0
            out[p].append(buf)
    return {p: np.concatenate(v) for p, v in out.items()}


def block_mean_us(states: list[tuple[Any, ...]], pair: tuple[str, str], repeats: int) -> float:
    """Mean cost [us] from timing whole passes over the states (no per-call timer)."""
    prm = _params(*pair)

    def one_pass() -> None:
        for robot, ref, mem in states:
            control(robot, ref, mem, prm, SCALAR)

    best, _ = common.best_of(one_pass, repeats)
    return best / len(states) * 1e6


def numpy_single_us(states: list[tuple[Any, ...]], pair: tuple[str, str], n_calls: int) -> float:
    """Median cost [us] of the same step on the numpy backend with arrays of one run."""
    prm = _params(*pair)
    pc = time.perf_counter_ns
    arr = []
    for robot, ref, mem in states[:n_calls]:
        r1 = tuple(np.array([c]) for c in robot)
        arr.append((r1, ref, np.array([mem])))
    buf = np.empty(len(arr))
    for i, (robot, ref, mem) in enumerate(arr):
        t0 = pc()
        control(robot, ref, mem, prm, NUMPY)
        buf[i] = pc() - t0
    return float(np.median(buf)) / 1000.0


def run(quick: bool = False, n_states: int | None = None, rounds: int | None = None,
        out_dir: Path | None = None, profile: bool = True) -> dict[str, Any]:
    """Run the benchmark, print the table, write ``control_step.json``; return the data."""
    n_states = n_states or (200 if quick else 2000)
    rounds = rounds or (2 if quick else 5)
    duration = 2.0 if quick else 17.0
    t_start = time.perf_counter()
    states = sample_states(n_states, duration)
    pairs = configs()
    overhead = common.timer_overhead_ns(2000 if quick else 20000)
    gc_was = gc.isenabled()  # left on: a node pays for its collections too
    durations = time_calls(states, pairs, rounds)
    kan = float(np.median(durations[('kanayama', '-')]))
    rows = []
    for p in pairs:
        d = durations[p]
        med = float(np.median(d))
        rows.append({
            'controller': p[0], 'law': p[1], 'calls': int(d.size),
            'median_us': med / 1000.0,
            'p99_us': common.percentile_us(d, 99.0),
            'p999_us': common.percentile_us(d, 99.9),
            'max_us': float(d.max()) / 1000.0,
            'ratio_to_kanayama': med / kan,
            'block_mean_us': block_mean_us(states, p, 1 if quick else 3),
        })
    worst = max(r['median_us'] for r in rows)
    np_rows = [{'controller': c, 'law': law, 'numpy_n1_median_us':
                numpy_single_us(states, (c, law), 50 if quick else 500),
                'scalar_median_us': next(r['median_us'] for r in rows
                                         if r['controller'] == c and r['law'] == law)}
               for c, law in (('smc', 'proposed'), ('kanayama', '-'))]
    prof: list[dict[str, Any]] = []
    if profile:
        prm = _params('smc', 'proposed')
        prof = common.profile_top(
            lambda: [control(r, ref, m, prm, SCALAR) for r, ref, m in states], top=12)
    data = {
        'goal': {'median_us_below': GOAL_MEDIAN_US, 'met': worst < GOAL_MEDIAN_US,
                 'worst_median_us': worst},
        'settings': {'states': len(states), 'rounds': rounds, 'source_run_s': duration,
                     'backend': 'scalar', 'gc_enabled': gc_was, 'quick': quick},
        'timer_overhead_us': overhead / 1000.0,
        'rows': rows,
        'numpy_backend_single_run': np_rows,
        'profile_smc_proposed': prof,
        'wall_s': time.perf_counter() - t_start,
    }
    path = common.write_json(NAME, data, out_dir)
    print_report(data)
    print(f'wrote {path}')
    return data


def print_report(data: dict[str, Any]) -> None:
    """Print the tables of a result dict."""
    print(f"\n## Control step cost (float backend, {data['settings']['states']} Condition 2 states"
          f" x {data['settings']['rounds']} rounds; timer overhead "
          f"{data['timer_overhead_us']:.3f} us included)")
    print(common.table(
        ['controller', 'law', 'median us', 'p99 us', 'p99.9 us', 'block mean us', 'x Kanayama'],
        [[r['controller'], r['law'], r['median_us'], r['p99_us'], r['p999_us'],
          r['block_mean_us'], r['ratio_to_kanayama']] for r in data['rows']]))
    g = data['goal']
    print(f"goal median < {g['median_us_below']} us: {'MET' if g['met'] else 'NOT MET'}"
          f" (worst median {g['worst_median_us']:.2f} us)")
    print(common.table(['controller', 'law', 'scalar median us', 'numpy N=1 median us'],
                       [[r['controller'], r['law'], r['scalar_median_us'],
                         r['numpy_n1_median_us']] for r in data['numpy_backend_single_run']]))


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--states', type=int, default=None, help='states sampled from the run')
    ap.add_argument('--rounds', type=int, default=None, help='interleaved timing rounds')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--no-profile', action='store_true', help='skip the cProfile pass')
    a = ap.parse_args(argv)
    run(a.quick, a.states, a.rounds, a.out_dir, not a.no_profile)
    return 0


if __name__ == '__main__':
    sys.exit(main())
