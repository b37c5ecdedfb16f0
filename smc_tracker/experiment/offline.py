"""
The offline experiment: every condition, limit setting and disturbance as batched simulations.

:func:`run_condition` is one batched :func:`~smc_tracker.core.simulate.simulate`
call (every disturbance x case x seed of a condition); :func:`run_experiment`
runs them all and writes the report (:mod:`.report`) and figures
(:mod:`.figures`).
"""

from __future__ import annotations

from pathlib import Path
import time
from typing import Sequence

import numpy as np

from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.metrics import metrics_of_run
from smc_tracker.core.references import condition1, condition2, PiecewiseVelocity
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.experiment.cases import Case, CASES, DISTURBANCES
from smc_tracker.experiment.figures import offline_figures
from smc_tracker.experiment.measure import (ConditionResult, extra_metrics, position_bound,
                                            RunMetrics)
from smc_tracker.experiment.report import offline_report

__all__ = ['run_condition', 'run_experiment']


def run_condition(name: str, traj: PiecewiseVelocity, duration: float, limits: LimitParams,
                  limits_name: str, seeds: int, dt: float,
                  disturbances: Sequence[str] = ('gaussian',),
                  cases: Sequence[Case] = CASES) -> dict[str, ConditionResult]:
    """One batched simulate call: every disturbance x case x seed; results per disturbance."""
    specs: list[RunSpec] = []
    index: list[tuple[str, Case, int]] = []
    for dist in disturbances:
        for case in cases:
            p = case.params(limits, dt)
            for s in range(seeds):
                specs.append(RunSpec(params=p, initial_pose=(0.0, 0.0, 0.0),
                                     disturbance=DisturbanceParams(seed=s, distribution=dist)))
                index.append((dist, case, s))
    t0 = time.perf_counter()
    out: dict[str, ConditionResult] = {}
    with np.errstate(all='ignore'):
        res = simulate(traj, specs, duration, dt)
        wall = time.perf_counter() - t0
        for dist in disturbances:
            out[dist] = ConditionResult(name, limits_name, dist, {}, {}, wall)
        for i, (dist, case, s) in enumerate(index):
            run = res.run(i)
            prm = specs[i].params
            core = metrics_of_run(run, prm)
            m: RunMetrics = {**core, **extra_metrics(run, core, prm)}
            out[dist].metrics.setdefault(case.key, []).append(m)
            if s == 0:   # arrays of its own: the batch is not kept
                out[dist].runs0[case.key] = run.copy()
    return out


def run_experiment(out: Path, seeds: int, dt: float, test_duration: float | None,
                   command: str, duration_scale: float = 1.0) -> Path:
    """Run every condition x limit setting x disturbance, write the report; returns its path."""
    t_start = time.perf_counter()
    conds = {'condition1': condition1(), 'condition2': condition2()}
    durations = {k: (test_duration if test_duration is not None
                     else duration_scale * float(v.duration))
                 for k, v in conds.items()}
    results: dict[tuple[str, str, str], ConditionResult] = {}
    for lim, limits in (('on', LimitParams.experiment()), ('off', LimitParams.off())):
        for name, traj in conds.items():
            per = run_condition(name, traj, durations[name], limits, lim, seeds, dt,
                                tuple(DISTURBANCES))
            for dist, r in per.items():
                results[(name, lim, dist)] = r
    sim_wall = time.perf_counter() - t_start
    out.mkdir(parents=True, exist_ok=True)
    figs = offline_figures(out, results)
    wall = time.perf_counter() - t_start
    bound3 = position_bound(conds['condition2'], LimitParams.experiment().v_max,
                            min(3.0, durations['condition2']))
    with np.errstate(all='ignore'):
        text = offline_report(results, figs, seeds, dt, durations, command, sim_wall, wall, bound3)
    path = out / 'experiment.md'
    path.write_text(text)
    return path
