"""
Benchmark 2: robot-steps per second of the batched offline simulation.

``core.simulate.simulate(..., backend='numpy', record=False)`` on batches of
1, 100 and 10,000 runs (random initial poses around the reference start,
one disturbance seed per run), against the plain Python loop over the same
runs (``backend='scalar'``; on big batches the loop runs a subset and its
per-step rate is reported). Each batch is timed at two durations: the
end-to-end rate is at the longer one, and the marginal (steady-state) rate
``N (K2 - K1) / (T2 - T1)`` separates the per-step cost from the per-call
setup (reference table, disturbance table, parameter stacking).

Then the paper's whole experiment: 2 conditions (Condition 1, 10 s;
Condition 2, 17 s), 5 controllers, 100 seeds, 1 ms step; one ``simulate``
call per condition. It is measured at two fractions of the durations and
extrapolated linearly to the full durations (the cost is linear in the
number of steps plus a setup); ``--full-experiment`` runs it whole.

Run: ``python bench/bench_simulate.py [--quick] [--full-experiment]``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time
from typing import Any, Sequence

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_simulate
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.core.references import Circle, condition1, condition2, Trajectory  # noqa: E402
from smc_tracker.core.simulate import RunSpec, simulate  # noqa: E402

NAME = 'simulate'
GOAL_RATE = 5e6           # robot-steps/s at 10,000 runs
GOAL_EXPERIMENT_S = 20.0  # the paper's whole experiment
# the five controllers of the experiment: the approach-angle SMC with each reaching law,
# the atan-surface SMC and the Kanayama baseline
EXPERIMENT_CONTROLLERS = (('smc', 'proposed'), ('smc', 'power'), ('smc', 'sign'),
                          ('smc-atan', 'proposed'), ('kanayama', 'proposed'))


def make_runs(n: int, trajectory: Trajectory, seed: int = 0,
              params: ControllerParams | None = None) -> list[RunSpec]:
    """``n`` runs with random initial poses around the reference start and distinct seeds."""
    rng = np.random.default_rng(seed)
    r0 = trajectory.sample(0.0)
    prm = params or ControllerParams()
    out = []
    for i in range(n):
        pose = (r0.x + float(rng.normal(0.0, 0.5)), r0.y + float(rng.normal(0.0, 0.5)),
                r0.theta + float(rng.uniform(-1.0, 1.0)))
        out.append(RunSpec(params=prm, initial_pose=pose,
                           disturbance=DisturbanceParams(seed=seed * 1_000_003 + i)))
    return out


def _time_sim(trajectory: Trajectory, runs: Sequence[RunSpec], duration: float, backend: str,
              repeats: int, record: bool = False) -> float:
    best, _ = common.best_of(
        lambda: simulate(trajectory, runs, duration, backend=backend, record=record), repeats)
    return best


def bench_batch(n: int, trajectory: Trajectory, d1: float, d2: float, scalar_runs: int,
                repeats: int, dt: float = 0.001) -> dict[str, Any]:
    """Rates for one batch size: numpy end-to-end and marginal, scalar loop per step."""
    runs = make_runs(n, trajectory, seed=n)
    k1, k2 = int(round(d1 / dt)), int(round(d2 / dt))
    t1 = _time_sim(trajectory, runs, d1, 'numpy', repeats)
    t2 = _time_sim(trajectory, runs, d2, 'numpy', repeats)
    sub = runs[:max(1, min(n, scalar_runs))]
    ts = _time_sim(trajectory, sub, d2, 'scalar', repeats)
    rate_e2e = n * k2 / t2
    rate_marg = n * (k2 - k1) / (t2 - t1) if t2 > t1 else math.nan
    rate_scalar = len(sub) * k2 / ts
    return {
        'runs': n, 'steps_short': k1, 'steps_long': k2,
        'numpy_s_short': t1, 'numpy_s_long': t2,
        'numpy_rate_end_to_end': rate_e2e, 'numpy_rate_marginal': rate_marg,
        'setup_s_estimate': t2 - (t2 - t1) * k2 / (k2 - k1),
        'us_per_batch_step_marginal': (t2 - t1) / (k2 - k1) * 1e6,
        'scalar_runs_timed': len(sub), 'scalar_s': ts, 'scalar_rate': rate_scalar,
        'speedup_end_to_end': rate_e2e / rate_scalar,
    }


def experiment_runs(n_seeds: int, trajectory: Trajectory) -> list[RunSpec]:
    """Build the runs of one condition: every experiment controller x every seed."""
    r0 = trajectory.sample(0.0)
    out = []
    for ctrl, law in EXPERIMENT_CONTROLLERS:
        prm = ControllerParams(controller=ctrl, law=law)
        for s in range(n_seeds):
            out.append(RunSpec(params=prm, initial_pose=(r0.x - 1.0, r0.y - 1.0, 0.0),
                               disturbance=DisturbanceParams(seed=s)))
    return out


def bench_experiment(n_seeds: int, fractions: Sequence[float], record: bool,
                     full: bool) -> dict[str, Any]:
    """Time the paper's experiment at ``fractions`` of its durations; extrapolate to 1."""
    conds = (('condition1', condition1(), 10.0), ('condition2', condition2(), 17.0))
    runs = {name: experiment_runs(n_seeds, tr) for name, tr, _ in conds}

    def at(frac: float) -> float:
        t0 = time.perf_counter()
        for name, tr, dur in conds:
            simulate(tr, runs[name], dur * frac, record=record)
        return time.perf_counter() - t0

    meas = [(f, at(f)) for f in fractions]
    (fa, ta), (fb, tb) = meas[0], meas[-1]
    slope = (tb - ta) / (fb - fa) if fb != fa else tb / fb
    intercept = ta - slope * fa
    out: dict[str, Any] = {
        'seeds_timed': n_seeds, 'record': record,
        'controllers': [f'{c}/{law}' if c != 'kanayama' else c for c, law in
                        EXPERIMENT_CONTROLLERS],
        'measured': [{'fraction_of_duration': f, 'seconds': t} for f, t in meas],
        'extrapolated_full_s': intercept + slope,
        'how': ('linear fit of time against the fraction of the durations, evaluated at 1'
                + ('' if n_seeds == 100 else f'; {n_seeds} seeds timed, not scaled to 100')),
        'robot_steps_full': len(EXPERIMENT_CONTROLLERS) * 100 * (10000 + 17000),
    }
    if full:
        out['measured_full_s'] = at(1.0)
    return out


def run(quick: bool = False, full_experiment: bool = False, out_dir: Path | None = None,
        profile: bool = True) -> dict[str, Any]:
    """Run the benchmark, print the tables, write ``simulate.json``; return the data."""
    t_start = time.perf_counter()
    tr = condition2()
    if quick:
        plan = [(1, 0.02, 0.04, 1), (100, 0.01, 0.02, 3), (1000, 0.005, 0.01, 3)]
        repeats, seeds, fracs = 1, 4, (0.002, 0.004)
    else:
        plan = [(1, 1.0, 2.0, 1), (100, 0.5, 1.0, 10), (10000, 0.1, 0.2, 10)]
        repeats, seeds, fracs = 2, 100, (0.05, 0.1)
    batches = [bench_batch(n, tr, d1, d2, ns, repeats) for n, d1, d2, ns in plan]
    circle = bench_batch(plan[1][0], Circle(), plan[1][1], plan[1][2], plan[1][3], repeats)
    circle['reference'] = 'circle'
    exp = bench_experiment(seeds, fracs, record=True, full=full_experiment and not quick)
    exp_norec = bench_experiment(seeds, fracs, record=False, full=False)
    big = batches[-1]
    prof: dict[str, list[dict[str, Any]]] = {}
    if profile:
        for n, d in ((plan[1][0], plan[1][2]), (plan[2][0], plan[2][2])):
            runs = make_runs(n, tr, seed=n)
            prof[f'numpy_{n}_runs_{int(round(d * 1000))}_steps'] = common.profile_top(
                lambda runs=runs, d=d: simulate(tr, runs, d, record=False), top=15)
    data = {
        'goal': {
            'rate_at_10000_runs_at_least': GOAL_RATE,
            'rate_met_end_to_end': big['runs'] >= 10000 and big['numpy_rate_end_to_end']
            >= GOAL_RATE,
            'rate_met_marginal': big['runs'] >= 10000 and big['numpy_rate_marginal'] >= GOAL_RATE,
            'experiment_below_s': GOAL_EXPERIMENT_S,
            'experiment_met': (not quick) and exp['extrapolated_full_s'] < GOAL_EXPERIMENT_S,
        },
        'settings': {'reference': 'condition2', 'dt': 0.001, 'repeats_best_of': repeats,
                     'controller': 'smc/proposed', 'quick': quick},
        'batches': batches,
        'circle_batch': circle,
        'experiment_record': exp,
        'experiment_no_record': exp_norec,
        'profiles': prof,
        'wall_s': 0.0,
    }
    data['wall_s'] = time.perf_counter() - t_start
    path = common.write_json(NAME, data, out_dir)
    print_report(data)
    print(f'wrote {path}')
    return data


def print_report(data: dict[str, Any]) -> None:
    """Print the tables of a result dict."""
    print('\n## Batched simulation (smc/proposed, Condition 2, dt 1 ms, record=False)')
    rows = [*data['batches'], data['circle_batch']]
    print(common.table(
        ['runs', 'ref', 'steps', 'numpy steps/s', 'marginal steps/s', 'setup s',
         'us/batch-step', 'scalar steps/s', 'scalar runs', 'speedup'],
        [[b['runs'], b.get('reference', 'condition2'), b['steps_long'],
          b['numpy_rate_end_to_end'], b['numpy_rate_marginal'], b['setup_s_estimate'],
          b['us_per_batch_step_marginal'], b['scalar_rate'], b['scalar_runs_timed'],
          b['speedup_end_to_end']] for b in rows], nd=3))
    g = data['goal']
    print(f"goal >= {g['rate_at_10000_runs_at_least']:.0e} robot-steps/s at 10,000 runs: "
          f"end-to-end {'MET' if g['rate_met_end_to_end'] else 'NOT MET'}, "
          f"marginal {'MET' if g['rate_met_marginal'] else 'NOT MET'}")
    for key in ('experiment_record', 'experiment_no_record'):
        e = data[key]
        meas = ', '.join(f"{m['fraction_of_duration']:g}: {m['seconds']:.2f} s"
                         for m in e['measured'])
        full = f", measured full {e['measured_full_s']:.1f} s" if 'measured_full_s' in e else ''
        print(f"paper experiment (record={e['record']}, {e['seeds_timed']} seeds): "
              f"fractions {meas} -> extrapolated {e['extrapolated_full_s']:.1f} s{full}")
    print(f"goal experiment < {g['experiment_below_s']} s: "
          f"{'MET' if g['experiment_met'] else 'NOT MET'}")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--full-experiment', action='store_true',
                    help='also run the whole paper experiment (minutes)')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--no-profile', action='store_true', help='skip the cProfile pass')
    a = ap.parse_args(argv)
    run(a.quick, a.full_experiment, a.out_dir, not a.no_profile)
    return 0


if __name__ == '__main__':
    sys.exit(main())
