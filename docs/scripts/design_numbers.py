"""
Every measured number of docs/design.md sections 1 and 2, from the committed code.

Run from the repository root: ``python docs/scripts/design_numbers.py`` prints
``name: value`` for each number as design.md writes it (about 3-6 minutes on 2
loaded cores). ``test/unit/docs/test_design_numbers.py`` runs :func:`numbers` and checks
that every measured number in those sections is one of them.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from smc_tracker.core.controllers import control, ControllerParams, initial_memory  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.core.limits import LimitParams, SAT_DET  # noqa: E402
from smc_tracker.core.metrics import metrics_of_run  # noqa: E402
from smc_tracker.core.references import (  # noqa: E402
    Circle, condition1, condition2, PiecewiseVelocity, Reference,
)
from smc_tracker.core.simulate import RunSpec, simulate  # noqa: E402

NO_DIST = DisturbanceParams(enabled=False)
SEEDS = 5          # disturbance seeds of the stochastic numbers (section 2.2, 2.4)
OLD_FILTER_SEEDS = 20


def _g(x: float, digits: int = 2) -> str:
    """Format like the text: ``digits`` significant digits, plain or e-notation."""
    if x == 0.0:
        return '0'
    if abs(x) < 1e-3 or abs(x) >= 1e5:
        return f'{x:.{digits - 1}e}'.replace('e-0', 'e-').replace('e+0', 'e+')
    return f'{x:.{digits}g}' if abs(x) < 10 ** digits else f'{x:.0f}'


def _f(x: float, decimals: int) -> str:
    return f'{x:.{decimals}f}'


# ---------------------------------------------------------------- section 1

def det_check(n: int = 1000, seed: int = 7) -> float:
    """Max |det - x_e^2 / rho^2| of smc-paper over random poses and moving references."""
    rng = np.random.default_rng(seed)
    prm = ControllerParams(controller='smc-paper', limits=LimitParams.off())
    worst = 0.0
    for _ in range(n):
        robot = (*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi),
                 rng.uniform(-2, 2), rng.uniform(-2, 2))
        ref = Reference(0.0, *rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi),
                        rng.uniform(0.5, 3.0), rng.uniform(-1, 1), 0.0, 0.0)
        cmd = control(tuple(map(float, robot)), ref, initial_memory(ref, prm), prm)
        rho2 = cmd.xe ** 2 + cmd.ye ** 2
        worst = max(worst, abs(float(cmd.det) - float(cmd.xe) ** 2 / rho2))
    return worst


def sdot_residuals() -> tuple[list[float], float]:
    """
    Median and 99th percentile of |forward-difference s_dot - D|, six runs.

    Circle from [1, -1, 0.5], undisturbed, limits off, dt = 0.1 ms, 3 s; laws
    (18), (20), (21) for smc and smc-paper; steps where sgn(s) does not change,
    the determinant floor is inactive and theta_ca does not wrap.
    """
    dt = 1e-4
    specs = [RunSpec(ControllerParams(controller=c, law=law, limits=LimitParams.off(), dt=dt),
                     initial_pose=(1.0, -1.0, 0.5), disturbance=NO_DIST)
             for c in ('smc', 'smc-paper') for law in ('sign', 'power', 'proposed')]
    res = simulate(Circle(), specs, 3.0, dt)
    meds, p99 = [], 0.0
    for i, spec in enumerate(specs):
        p = spec.params
        run = res.run(i)
        resid = []
        for s, r, k, lg, tca in (('s1', 'r1', p.k1, p.l1, None), ('s2', 'r2', p.k2, p.l2, 1)):
            sv = np.asarray(run.signal(s))
            dd = -(k * np.asarray(run.signal(r)) + lg) * np.sign(sv)
            sdot = np.diff(sv) / dt
            ok = (np.sign(sv[1:]) == np.sign(sv[:-1])) \
                & ((np.asarray(run.signal('saturation'))[:-1].astype(int) & SAT_DET) == 0)
            if tca is not None:
                ok &= np.abs(np.diff(np.asarray(run.signal('theta_ca')))) < 1.0
            resid.append(np.abs(sdot - dd[:-1])[ok])
        a = np.concatenate(resid)
        meds.append(float(np.median(a)))
        p99 = max(p99, float(np.percentile(a, 99)))
    return meds, p99


# ---------------------------------------------------------------- section 2.1

def filter_step() -> dict[str, float]:
    """Max |s2| and |wdot| on [3, 3.5] s of Condition 2 (undisturbed, limits on), two filters."""
    out = {}
    specs = [RunSpec(ControllerParams(lookahead_filter=tf, limits=LimitParams.experiment()),
                     disturbance=NO_DIST) for tf in (0.3, 0.001)]
    res = simulate(condition2(), specs, 3.5)
    t = res.t[:-1]
    win = (t >= 3.0) & (t <= 3.5)
    for i, name in enumerate(('f03', 'f0001')):
        out[f'{name}_s2'] = float(np.max(np.abs(res.signals['s2'][i][win])))
        out[f'{name}_wdot'] = float(np.max(np.abs(res.signals['wdot'][i][win])))
    return out


# ---------------------------------------------------------------- sections 2.2 and 2.4

def _mean(vals: list[Any]) -> float:
    a = [float(v) for v in vals if v is not None]
    return float(np.mean(a)) if a else math.nan


def seeded(traj: PiecewiseVelocity, duration: float, cases: dict[str, ControllerParams],
           limits: dict[str, LimitParams]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """Metrics of every case x limit setting over SEEDS Gaussian seeds, one simulate call."""
    keys, specs = [], []
    for ck, prm in cases.items():
        for lk, lim in limits.items():
            for s in range(SEEDS):
                keys.append((ck, lk))
                specs.append(RunSpec(prm.with_(limits=lim), disturbance=DisturbanceParams(seed=s)))
    with np.errstate(all='ignore'):
        res = simulate(traj, specs, duration)
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for i, k in enumerate(keys):
        run = res.run(i)
        m = metrics_of_run(run, specs[i].params)
        m['diverged'] = not math.isnan(float(run.diverged_at))
        out.setdefault(k, []).append(m)
    return out


def _worst_after_steps(m: dict[str, Any]) -> float | None:
    """Largest settling time of the segments after the first; None if one never settles."""
    st = (m.get('segment_settling_times_s') or [None])[1:]
    return None if not st or any(x is None for x in st) else max(st)


def old_filter() -> dict[str, float]:
    """Condition 2, limits off, law (21), lookahead_filter 0.1 s: divergences over 20 seeds."""
    prm = ControllerParams(limits=LimitParams.off(), lookahead_filter=0.1)
    specs = [RunSpec(prm, disturbance=DisturbanceParams(seed=s)) for s in range(OLD_FILTER_SEEDS)]
    with np.errstate(all='ignore'):
        res = simulate(condition2(), specs, 8.0)
    div = res.diverged_at[~np.isnan(res.diverged_at)]
    out = {'n': float(len(div))}
    if len(div):
        out['lo'], out['hi'] = float(div.min()), float(div.max())
        dets = []
        t = res.t[:-1]
        for i in np.flatnonzero(~np.isnan(res.diverged_at)):
            win = (t >= res.diverged_at[i] - 0.05) & (t < res.diverged_at[i] - 0.002)
            dets.append(np.nanmin(np.abs(res.signals['det'][i][win])))
        out['det_min'] = float(np.min(dets))
    return out


# ---------------------------------------------------------------- section 2.3

STARTS = ((-1.0, 1.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.5, 0.0, math.pi),
          (2.0, -0.5, 2.5))
FLOOR_CONFIGS = (('floor-on', 'smc', 0.05, 'on'), ('nofloor-on', 'smc', 0.0, 'on'),
                 ('floor-off', 'smc', 0.05, 'off'), ('nofloor-off', 'smc', 0.0, 'off'),
                 ('paper-off', 'smc-paper', 0.05, 'off'))


def floor_table() -> dict[tuple[int, str], str]:
    """Each start x config against a line leaving the origin at 1 m/s along x, 10 s."""
    line = PiecewiseVelocity(start=(0.0, 0.0, 0.0), segments=((10.0, 1.0, 0.0),))
    specs, keys = [], []
    for si, st in enumerate(STARTS):
        for name, ctrl, dmin, lim in FLOOR_CONFIGS:
            prm = ControllerParams(controller=ctrl, det_min=dmin,
                                   limits=(LimitParams.experiment() if lim == 'on'
                                           else LimitParams.off()))
            specs.append(RunSpec(prm, initial_pose=st, disturbance=NO_DIST))
            keys.append((si, name))
    with np.errstate(all='ignore'):
        res = simulate(line, specs, 10.0)
    out = {}
    for i, k in enumerate(keys):
        run = res.run(i)
        if not math.isnan(float(run.diverged_at)):
            out[k] = f'diverges at {_g(float(run.diverged_at))} s'
            continue
        m = metrics_of_run(run, specs[i].params)
        if m['settling_time_s'] is not None:
            out[k] = f'converges (settles {_g(m["settling_time_s"], 3)} s)'
        else:
            out[k] = (f'finite, does not converge ({_g(m["final_position_error_m"], 3)} m '
                      'off)')
    return out


def numbers() -> dict[str, str]:
    """Every number of design.md sections 1-2 that a run measures, formatted as written."""
    out: dict[str, str] = {}
    out['det_check'] = _g(det_check())
    meds, p99 = sdot_residuals()
    out['sdot_med_lo'], out['sdot_med_hi'] = _g(min(meds)), _g(max(meds))
    out['sdot_p99'] = _g(p99)
    fs = filter_step()
    out['f03_s2'], out['f03_wdot'] = _g(fs['f03_s2']), _g(fs['f03_wdot'])
    out['f0001_s2'], out['f0001_wdot'] = _g(fs['f0001_s2']), _g(fs['f0001_wdot'])
    lims = {'on': LimitParams.experiment(), 'off': LimitParams.off()}
    c1 = seeded(condition1(), 10.0, {
        'smc': ControllerParams(), 'smc-lam1': ControllerParams(lambda1=1.0, lambda2=1.0),
        'paper': ControllerParams(controller='smc-paper', lambda1=1.0, lambda2=1.0)}, lims)
    for ck in ('smc', 'smc-lam1', 'paper'):
        for lk in ('on', 'off'):
            ms = c1[(ck, lk)]
            out[f'c1_{ck}_{lk}_head'] = _g(_mean([m['final_heading_error_rad'] for m in ms]))
            if ck != 'paper':   # its heading never settles
                out[f'c1_{ck}_{lk}_settle'] = _g(_mean([m['settling_time_s'] for m in ms]), 3)
    c2 = seeded(condition2(), 17.0, {
        'smc': ControllerParams(), 'smc-lam1': ControllerParams(lambda1=1.0, lambda2=1.0)},
        lims)
    for ck in ('smc', 'smc-lam1'):
        for lk in ('on', 'off'):
            ms = c2[(ck, lk)]
            if lk == 'off':   # with the limits no law reaches S before the step at 3 s
                out[f'c2_{ck}_{lk}_reach'] = _g(_mean([m['reaching_time_first_entry_s']
                                                       for m in ms]), 3)
            # worst settling after a velocity step (segments 1-4: from 3, 7.7, 10, 15 s)
            out[f'c2_{ck}_{lk}_step_settle'] = _g(_mean([_worst_after_steps(m) for m in ms]), 3)
    of = old_filter()
    out['old_n'] = f'{int(of["n"])} of {OLD_FILTER_SEEDS}'
    if of['n']:
        out['old_lo'], out['old_hi'] = _f(of['lo'], 2), _f(of['hi'], 2)
        out['old_det_min'] = _g(of['det_min'])
    for (si, name), txt in floor_table().items():
        out[f'floor_{si}_{name}'] = txt
    return out


def main() -> int:
    """Print every number as ``name: value``."""
    for k, v in numbers().items():
        print(f'{k}: {v}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
