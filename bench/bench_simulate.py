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
number of steps plus a setup), then run whole (``--no-full-experiment``
skips that; ``--quick`` only extrapolates from 4 seeds).

Run: ``python bench/bench_simulate.py [--quick] [--no-full-experiment]``.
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
from smc_tracker.core.limits import (  # noqa: E402
    apply_limits, SAT_LAT, SAT_TAU, SAT_V, SAT_VDOT, SAT_W, SAT_WDOT)
from smc_tracker.core.model import accel_from_torque, step, torque_from_accel  # noqa: E402
from smc_tracker.core.ops import NUMPY  # noqa: E402
from smc_tracker.core.references import Circle, condition1, condition2, Trajectory  # noqa: E402
from smc_tracker.core.references import Reference  # noqa: E402
from smc_tracker.core.simulate import (  # noqa: E402
    _disturbance_table, _stack_params, RunSpec, simulate)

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


def setup_seconds(trajectory: Trajectory, runs: Sequence[RunSpec], duration: float,
                  dt: float = 0.001) -> dict[str, float]:
    """
    Time the per-call setup of ``simulate`` (numpy backend) piece by piece.

    The pieces are the calls ``simulate`` makes before its step loop: the
    reference table (a Python loop over ``trajectory.sample``), the (N, K, 2)
    disturbance table, the parameter stacking and the per-step ``Reference``
    rows.
    """
    k_steps = int(round(duration / dt))
    t = np.arange(k_steps + 1) * dt
    t0 = time.perf_counter()
    refs = np.array([tuple(trajectory.sample(float(tk))) for tk in t])
    t1 = time.perf_counter()
    _disturbance_table(runs, k_steps, dt)
    t2 = time.perf_counter()
    _stack_params([r.params for r in runs])
    t3 = time.perf_counter()
    [Reference(*row) for row in refs]
    t4 = time.perf_counter()
    return {'reference_table_s': t1 - t0, 'disturbance_table_s': t2 - t1,
            'stack_params_s': t3 - t2, 'reference_rows_s': t4 - t3, 'total_s': t4 - t0}


def bench_batch(n: int, trajectory: Trajectory, d1: float, d2: float, scalar_runs: int,
                repeats: int, dt: float = 0.001) -> dict[str, Any]:
    """
    Rates for one batch size: numpy end-to-end, loop-only and marginal; the scalar loop.

    Loop-only = N K2 / (T2 - setup), the setup timed piece by piece (best of
    ``repeats``); marginal = N (K2 - K1) / (T2 - T1).
    """
    runs = make_runs(n, trajectory, seed=n)
    k1, k2 = int(round(d1 / dt)), int(round(d2 / dt))
    t1 = _time_sim(trajectory, runs, d1, 'numpy', repeats)
    t2 = _time_sim(trajectory, runs, d2, 'numpy', repeats)
    setups = [setup_seconds(trajectory, runs, d2, dt) for _ in range(max(1, repeats))]
    setup = min(setups, key=lambda x: x['total_s'])
    sub = runs[:max(1, min(n, scalar_runs))]
    ts = _time_sim(trajectory, sub, d2, 'scalar', repeats)
    rate_e2e = n * k2 / t2
    rate_marg = n * (k2 - k1) / (t2 - t1) if t2 > t1 else math.nan
    loop_s = t2 - setup['total_s']
    rate_scalar = len(sub) * k2 / ts
    return {
        'runs': n, 'steps_short': k1, 'steps_long': k2,
        'numpy_s_short': t1, 'numpy_s_long': t2,
        'numpy_rate_end_to_end': rate_e2e,
        'numpy_rate_loop_only': n * k2 / loop_s if loop_s > 0.0 else math.nan,
        'numpy_rate_marginal': rate_marg,
        'setup': setup,
        'us_per_batch_step_loop_only': loop_s / k2 * 1e6,
        'scalar_runs_timed': len(sub), 'scalar_s': ts, 'scalar_rate': rate_scalar,
        'speedup_end_to_end': rate_e2e / rate_scalar,
    }


def proto_step(x: tuple[Any, ...], accel: tuple[Any, Any], dt: float) -> tuple[Any, ...]:
    """
    Prototype of ``model.step`` with two sin/cos instead of eight.

    The stage headings differ from theta by small angles d (|d| <= dt |w|);
    their cos/sin come from rotating (cos theta, sin theta) by d with Taylor
    polynomials (error below d^8/40320, 1e-20 at d = 0.005). Falls back to
    the core step when some |d| >= 0.05 or is not finite.
    """
    px, py, th, v, w = x
    a, al = accel
    h2 = 0.5 * dt
    v2, w2 = v + a * h2, w + al * h2
    v4, w4 = v + a * dt, w + al * dt
    d2, d3, d4 = h2 * w, h2 * w2, dt * w2
    if not max(float(np.max(np.abs(d2))), float(np.max(np.abs(d4)))) < 0.05:
        return step(x, accel, dt)
    c1, s1 = np.cos(th), np.sin(th)
    c2, s2 = _rotate(c1, s1, d2)
    c3, s3 = _rotate(c1, s1, d3)
    c4, s4 = _rotate(c1, s1, d4)
    k = dt / 6.0
    nx = px + k * (v * c1 + 2.0 * v2 * c2 + 2.0 * v2 * c3 + v4 * c4)
    ny = py + k * (v * s1 + 2.0 * v2 * s2 + 2.0 * v2 * s3 + v4 * s4)
    return nx, ny, th + k * (w + 4.0 * w2 + w4), v4, w4


def _rotate(c: Any, s: Any, d: Any) -> tuple[Any, Any]:
    d2 = d * d
    cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 / 720.0))
    sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
    return c * cd - s * sd, s * cd + c * sd


def proto_apply_limits(vdot: Any, wdot: Any, v: Any, w: Any, prm: Any) -> tuple[Any, ...]:
    """Prototype of ``controllers.apply_limits`` (numpy): ufunc min/max instead of np.clip."""
    lim = prm.limits
    mx, mn = np.maximum, np.minimum
    sat = np.zeros(np.shape(vdot), dtype=np.int64)
    if lim.vdot_max > 0.0:
        sat += SAT_VDOT * (np.abs(vdot) > lim.vdot_max)
        vdot = mn(mx(vdot, -lim.vdot_max), lim.vdot_max)
    if lim.wdot_max > 0.0:
        sat += SAT_WDOT * (np.abs(wdot) > lim.wdot_max)
        wdot = mn(mx(wdot, -lim.wdot_max), lim.wdot_max)
    if lim.v_max > 0.0:
        lo, hi = (-lim.v_max - v) / prm.dt, (lim.v_max - v) / prm.dt
        sat += SAT_V * ((vdot < lo) | (vdot > hi))
        vdot = mn(mx(vdot, mn(lo, 0.0)), mx(hi, 0.0))
    if lim.w_max > 0.0:
        lo, hi = (-lim.w_max - w) / prm.dt, (lim.w_max - w) / prm.dt
        sat += SAT_W * ((wdot < lo) | (wdot > hi))
        wdot = mn(mx(wdot, mn(lo, 0.0)), mx(hi, 0.0))
    if lim.a_lat_max > 0.0:   # |v' w'| <= a_lat_max: the turn rate cut
        w_lat = lim.a_lat_max / mx(np.abs(v + vdot * prm.dt), 1e-9)
        lo, hi = (-w_lat - w) / prm.dt, (w_lat - w) / prm.dt
        sat += SAT_LAT * ((wdot < lo) | (wdot > hi))
        wdot = mn(mx(wdot, lo), hi)
        if lim.wdot_max > 0.0:
            wdot = mn(mx(wdot, -lim.wdot_max), lim.wdot_max)
    tau_r, tau_l = torque_from_accel(vdot, wdot, prm.robot)
    if lim.tau_max > 0.0:
        over = mx(np.abs(tau_r), np.abs(tau_l))
        cut = over > lim.tau_max
        sat += SAT_TAU * cut
        with np.errstate(divide='ignore', invalid='ignore'):
            scale = np.where(cut, lim.tau_max / over, 1.0)
        tau_r, tau_l = tau_r * scale, tau_l * scale
        vdot, wdot = accel_from_torque(tau_r, tau_l, prm.robot)
    return vdot, wdot, tau_r, tau_l, sat


def proto_disturbance_table(runs: Sequence[RunSpec], k_steps: int, dt: float) -> np.ndarray:
    """Prototype of ``simulate._disturbance_table``: draw only the samples needed."""
    out = np.zeros((len(runs), k_steps, 2))
    times = np.arange(k_steps) * dt
    for i, r in enumerate(runs):
        p = r.disturbance
        if not p.enabled or not k_steps:
            continue
        idx = np.floor(times / p.period + 1e-9).astype(int)
        smp = np.random.default_rng(p.seed).standard_normal((int(idx[-1]) + 1, 2))
        smp = smp * math.sqrt(p.variance)
        if p.clip > 0.0:
            smp = np.clip(smp, -p.clip, p.clip)
        out[i] = smp[idx]
    return out


def _interleaved_best(fa: Any, fb: Any, reps: int, rounds: int) -> tuple[float, float]:
    """Best per-call seconds of ``fa`` and ``fb``, timed alternately in ``rounds``."""
    best_a = best_b = math.inf
    for _ in range(rounds):
        for which in (0, 1):
            f = fa if which == 0 else fb
            t0 = time.perf_counter()
            for _ in range(reps):
                f()
            el = (time.perf_counter() - t0) / reps
            if which == 0:
                best_a = min(best_a, el)
            else:
                best_b = min(best_b, el)
    return best_a, best_b


def _maxdiff(a: Sequence[Any], b: Sequence[Any]) -> float:
    return max(float(np.max(np.abs(np.asarray(p, dtype=float) - np.asarray(q, dtype=float))))
               for p, q in zip(a, b))


def bench_prototypes(sizes: Sequence[int], quick: bool) -> list[dict[str, Any]]:
    """Time proposed core changes against the core functions, same inputs, same process."""
    rng = np.random.default_rng(7)
    prm = ControllerParams()
    rows = []
    reps, rounds = (3, 2) if quick else (100, 5)
    for n in sizes:
        x = (rng.normal(0.0, 3.0, n), rng.normal(0.0, 3.0, n), rng.uniform(-20.0, 20.0, n),
             rng.uniform(-6.0, 6.0, n), rng.uniform(-10.0, 10.0, n))
        acc = (rng.uniform(-20.0, 20.0, n), rng.uniform(-60.0, 60.0, n))
        cmd = (rng.normal(0.0, 30.0, n), rng.normal(0.0, 80.0, n), x[3], x[4])
        cases = [
            ('model.step: 2 sin/cos + rotation polynomials',
             lambda: step(x, acc, 0.001), lambda: proto_step(x, acc, 0.001)),
            ('controllers.apply_limits: np.minimum/np.maximum for np.clip',
             lambda: apply_limits(NUMPY, *cmd, prm), lambda: proto_apply_limits(*cmd, prm)),
        ]
        for name, fa, fb in cases:
            with np.errstate(all='ignore'):
                diff = _maxdiff(fa(), fb())
                ta, tb = _interleaved_best(fa, fb, reps, rounds)
            rows.append({'change': name, 'n': n, 'core_us': ta * 1e6, 'prototype_us': tb * 1e6,
                         'speedup': ta / tb, 'max_abs_diff': diff})
    k = 20 if quick else 200
    runs = make_runs(max(sizes), condition2(), seed=11)
    ta, tb = _interleaved_best(lambda: _disturbance_table(runs, k, 0.001),
                               lambda: proto_disturbance_table(runs, k, 0.001), 1,
                               1 if quick else 3)
    same = np.array_equal(_disturbance_table(runs, k, 0.001),
                          proto_disturbance_table(runs, k, 0.001))
    rows.append({'change': f'simulate._disturbance_table ({k} steps): exact draws',
                 'n': len(runs), 'core_us': ta * 1e6, 'prototype_us': tb * 1e6,
                 'speedup': ta / tb, 'max_abs_diff': 0.0 if same else math.inf})
    return rows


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
    out['full_s'] = out.get('measured_full_s', out['extrapolated_full_s'])
    out['full_s_method'] = 'measured' if full else 'extrapolated'
    return out


def run(quick: bool = False, full_experiment: bool = True, out_dir: Path | None = None,
        profile: bool = True) -> dict[str, Any]:
    """Run the benchmark, print the tables, write ``simulate.json``; return the data."""
    t_start = time.perf_counter()
    tr = condition2()
    if quick:
        plan = [(1, 0.02, 0.04, 1), (100, 0.01, 0.02, 3), (1000, 0.005, 0.01, 3)]
        repeats, seeds, fracs, proto_sizes = 1, 4, (0.002, 0.004), (100, 1000)
    else:
        plan = [(1, 1.0, 2.0, 1), (100, 0.5, 1.0, 10), (10000, 0.1, 0.2, 10)]
        repeats, seeds, fracs, proto_sizes = 3, 100, (0.1, 0.2), (1, 100, 10000)
    batches = [bench_batch(n, tr, d1, d2, ns, repeats) for n, d1, d2, ns in plan]
    circle = bench_batch(plan[1][0], Circle(), plan[1][1], plan[1][2], plan[1][3], repeats)
    circle['reference'] = 'circle'
    full = full_experiment and not quick
    exp = bench_experiment(seeds, fracs, record=True, full=full)
    exp_norec = bench_experiment(seeds, fracs, record=False, full=full)
    protos = bench_prototypes(proto_sizes, quick)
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
            'rate_met_loop_only': big['runs'] >= 10000
            and big['numpy_rate_loop_only'] >= GOAL_RATE,
            'experiment_below_s': GOAL_EXPERIMENT_S,
            'experiment_met_record': (not quick) and exp['full_s'] < GOAL_EXPERIMENT_S,
            'experiment_met_no_record': (not quick)
            and exp_norec['full_s'] < GOAL_EXPERIMENT_S,
        },
        'settings': {'reference': 'condition2', 'dt': 0.001, 'repeats_best_of': repeats,
                     'controller': 'smc/proposed', 'quick': quick},
        'batches': batches,
        'circle_batch': circle,
        'experiment_record': exp,
        'experiment_no_record': exp_norec,
        'prototypes': protos,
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
        ['runs', 'ref', 'steps', 'numpy steps/s', 'loop-only steps/s', 'marginal steps/s',
         'setup s', 'us/batch-step', 'scalar steps/s', 'scalar runs', 'speedup'],
        [[b['runs'], b.get('reference', 'condition2'), b['steps_long'],
          b['numpy_rate_end_to_end'], b['numpy_rate_loop_only'], b['numpy_rate_marginal'],
          b['setup']['total_s'], b['us_per_batch_step_loop_only'], b['scalar_rate'],
          b['scalar_runs_timed'], b['speedup_end_to_end']] for b in rows], nd=3))
    print('setup pieces [s]: ' + '; '.join(
        f"{b['runs']} runs: ref table {b['setup']['reference_table_s']:.3f}, disturbance "
        f"{b['setup']['disturbance_table_s']:.3f}, params {b['setup']['stack_params_s']:.3f}, "
        f"ref rows {b['setup']['reference_rows_s']:.3f}" for b in data['batches']))
    g = data['goal']
    print(f"goal >= {g['rate_at_10000_runs_at_least']:.0e} robot-steps/s at 10,000 runs: "
          f"end-to-end {'MET' if g['rate_met_end_to_end'] else 'NOT MET'}, "
          f"loop-only {'MET' if g['rate_met_loop_only'] else 'NOT MET'}")
    for key in ('experiment_record', 'experiment_no_record'):
        e = data[key]
        meas = ', '.join(f"{m['fraction_of_duration']:g}: {m['seconds']:.2f} s"
                         for m in e['measured'])
        full = f", measured full {e['measured_full_s']:.1f} s" if 'measured_full_s' in e else ''
        print(f"paper experiment (record={e['record']}, {e['seeds_timed']} seeds): "
              f"fractions {meas} -> extrapolated {e['extrapolated_full_s']:.1f} s{full}")
    print(f"goal experiment < {g['experiment_below_s']} s: with the record "
          f"{'MET' if g['experiment_met_record'] else 'NOT MET'}, without "
          f"{'MET' if g['experiment_met_no_record'] else 'NOT MET'}")
    print('\n## Prototypes of proposed core changes (same inputs, interleaved timing)')
    print(common.table(['change', 'N', 'core us', 'prototype us', 'speedup', 'max |diff|'],
                       [[r['change'], r['n'], r['core_us'], r['prototype_us'], r['speedup'],
                         f"{r['max_abs_diff']:.1e}"] for r in data['prototypes']]))


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configuration (smoke test)')
    ap.add_argument('--no-full-experiment', action='store_true',
                    help='skip the whole paper experiment (only fractions, extrapolated)')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--no-profile', action='store_true', help='skip the cProfile pass')
    a = ap.parse_args(argv)
    run(a.quick, not a.no_full_experiment, a.out_dir, not a.no_profile)
    return 0


if __name__ == '__main__':
    sys.exit(main())
