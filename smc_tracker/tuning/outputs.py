"""
The outputs of a tune: the tuned gains as YAML, the summary of default against tuned.

:func:`write_outputs` evaluates the default and the tuned gains on the
training and validation scenarios of a :class:`~smc_tracker.tuning.setup.TuneSetup`
and writes ``DIR/tuned.yaml`` (:func:`tuned_yaml`: node parameter format,
only the tuned keys and the controller they belong to), ``DIR/summary.json``
and ``DIR/report.md`` with figures (:mod:`smc_tracker.tuning.report`).
"""

from __future__ import annotations

from dataclasses import asdict
import json
import math
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.tuning.batch import BatchEvaluator, CandidateResult, Scenario
from smc_tracker.tuning.objective import (aggregate_runs, CHATTERING_MEASURE, TERMS,
                                          VELOCITY_TOLERANCE)
from smc_tracker.tuning.search import SearchResult, SIGMA0
from smc_tracker.tuning.setup import TuneSetup

__all__ = ['format_yaml_value', 'tuned_yaml', 'objective_text', 'write_outputs']


def format_yaml_value(val: Any) -> str:
    """Write ``val`` as a YAML scalar rclpy and PyYAML read back alike (doubles keep a point)."""
    if isinstance(val, str):
        return "'" + val.replace("'", "''") + "'"
    if isinstance(val, bool):
        return 'true' if val else 'false'
    f = float(val)
    text = repr(f)
    if 'e' in text or 'E' in text:   # YAML 1.1 floats need a point and a signed exponent
        mant, _, exp = f'{f:.17e}'.partition('e')
        return f'{mant}e{exp}' if exp[0] in '+-' else f'{mant}e+{exp}'
    return text if '.' in text else text + '.0'


def tuned_yaml(setup: TuneSetup, params: ControllerParams, interrupted: bool = False) -> str:
    """tuned.yaml: the smc_controller block with the tuned keys (and controller, law)."""
    hz = 1.0 / setup.base.dt
    lines = [
        f'# tuned by: {setup.command}',
        f'# gains for controller {params.controller}'
        + (f', law {params.law}' if params.controller != 'kanayama' else '')
        + f', tuned at the control period dt = {setup.base.dt:g} s ({hz:g} Hz):'
        ' run smc_controller with that dt.',
        '# only the tuned keys (and the controller they belong to); the rest keep their values.',
        '# use: --ros-args --params-file tuned.yaml, or smc-tracker simulate --config tuned.yaml',
    ]
    if interrupted:
        lines.append('# the search was interrupted (Ctrl-C): best gains found until then')
    lines += ['smc_controller:', '  ros__parameters:',
              f'    controller: {format_yaml_value(params.controller)}']
    if params.controller != 'kanayama':
        lines.append(f'    law: {format_yaml_value(params.law)}')
    for name in setup.space.names:
        lines.append(f'    {name}: {format_yaml_value(getattr(params, name))}')
    return '\n'.join(lines) + '\n'


def _json_num(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def _summarise_case(ev: BatchEvaluator, where: list[tuple[Any, int]], cand: CandidateResult,
                    offset: int, j: int) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Per-trajectory summary of one candidate; and its run slices (for figures)."""
    sc = ev.scenario
    per = sc.runs_per_case
    runs = [ev.run_slice(*where[offset + j * per + r], j) for r in range(per)]
    terms = cand.terms[j]
    mets = [ev.core_metrics(r) for r in runs]
    keys = [k for k in mets[0] if all(isinstance(m.get(k), (int, float)) and
                                      not isinstance(m.get(k), bool) for m in mets)]
    out = {
        'objective': _json_num(cand.per_case[sc.cases[j].name]),
        'feasible': all(t['feasible'] for t in terms),
        'infeasible_reasons': sorted({t['reason'] for t in terms if t['reason']}),
        'terms_mean': {k: _json_num(np.mean([t[k] for t in terms])) for k in TERMS},
        'terms_worst': {k: _json_num(np.max([t[k] for t in terms])) for k in TERMS},
        'metrics_mean': {k: _json_num(np.mean([m[k] for m in mets])) for k in keys},
        'metrics_worst': {k: _json_num(np.max([m[k] for m in mets])) for k in keys},
        'runs': per,
    }
    if len(sc.delays) > 1:   # the same, a delay at a time (the runs are seed, start, delay)
        labels = sc.run_labels()
        costs = cand.costs[j]
        out['by_delay'] = {}
        for d in sc.delays:
            sel = [r for r, (_, _, dl) in enumerate(labels) if dl == d]
            c_d = np.asarray([costs[r] for r in sel])
            out['by_delay'][str(d)] = {
                'objective': _json_num(aggregate_runs(c_d, ev.aggregate)),
                'feasible': all(terms[r]['feasible'] for r in sel),
                'terms_mean': {k: _json_num(np.mean([terms[r][k] for r in sel])) for k in TERMS},
                'terms_worst': {k: _json_num(np.max([terms[r][k] for r in sel])) for k in TERMS},
            }
    return out, runs


def _final_evaluation(setup: TuneSetup, sc: Scenario, default: ControllerParams,
                      tuned: ControllerParams) -> tuple[dict[str, Any], dict[str, Any]]:
    """Evaluate the default and tuned gains on a scenario in one batch: summary, run slices."""
    ev = BatchEvaluator(sc, setup.weights, setup.aggregate, setup.max_final_error)
    results, where = ev.evaluate([default, tuned])
    n = sc.runs_per_candidate
    out: dict[str, Any] = {'objective_default': _json_num(results[0].objective),
                           'objective_tuned': _json_num(results[1].objective),
                           'trajectories': {}}
    runs: dict[str, Any] = {}
    for j, case in enumerate(sc.cases):
        d, rd = _summarise_case(ev, where, results[0], 0, j)
        t, rt = _summarise_case(ev, where, results[1], n, j)
        out['trajectories'][case.name] = {'duration_s': case.duration, 'default': d,
                                          'tuned': t,
                                          'tuned_better': (t['objective'] is not None and (
                                              d['objective'] is None
                                              or t['objective'] < d['objective']))}
        runs[case.name] = (rd, rt, results[0].terms[j], results[1].terms[j])
    return out, runs


def _params_dict(p: ControllerParams, names: Sequence[str]) -> dict[str, float]:
    return {n: float(getattr(p, n)) for n in names}


def objective_text(setup: TuneSetup) -> str:
    agg = setup.aggregate
    agg_txt = {'worst': 'the worst case (maximum)', 'mean': 'the mean'}.get(
        str(agg), f'the {agg:g} quantile' if isinstance(agg, float) else str(agg))
    delays = setup.train.delays
    d_txt = (f' x {len(delays)} actuation delays ({", ".join(map(str, delays))} periods)'
             if len(delays) > 1 else (f' at an actuation delay of {delays[0]} periods'
                                      if delays[0] else ''))
    return (f'{setup.weights.formula()}; per trajectory, {agg_txt} of J_run over '
            f'{len(setup.train.seeds)} seeds x {len(setup.train.starts)} starts{d_txt}; J = mean '
            f'over the trajectories. Infeasible (J = inf): a diverged run, |v| or |w| above '
            f'{1 + VELOCITY_TOLERANCE:g} x its limit, or a final position error above '
            f'{setup.max_final_error:g} m. Chattering measure: {CHATTERING_MEASURE}.')


def write_outputs(setup: TuneSetup, res: SearchResult) -> dict[str, Any]:
    """Evaluate default vs tuned on train and validation; write the three outputs and figures."""
    from smc_tracker.tuning import report
    names = setup.space.names
    tuned = res.best.params
    train, train_runs = _final_evaluation(setup, setup.train, setup.base, tuned)
    val: dict[str, Any] | None = None
    val_runs: dict[str, Any] = {}
    if setup.validation is not None:
        val, val_runs = _final_evaluation(setup, setup.validation, setup.base, tuned)
    rate = res.robot_steps / res.sim_seconds if res.sim_seconds > 0 else None
    summary: dict[str, Any] = {
        'command': setup.command,
        'controller': setup.base.controller,
        'law': setup.base.law if setup.base.controller != 'kanayama' else None,
        'dt_s': setup.base.dt,
        'objective': {
            'text': objective_text(setup),
            'weights': dict(setup.weights.values),
            'scales': {k: s for k, (s, _, _) in TERMS.items()},
            'units': {k: u for k, (_, u, _) in TERMS.items()},
            'aggregate': setup.aggregate,
            'chattering_measure': CHATTERING_MEASURE,
            'max_final_error_m': setup.max_final_error,
        },
        'objective_default': {'train': train['objective_default'],
                              'validation': val['objective_default'] if val else None},
        'objective_tuned': {'train': train['objective_tuned'],
                            'validation': val['objective_tuned'] if val else None},
        'default_params': _params_dict(setup.base, names),
        'tuned_params': _params_dict(tuned, names),
        'search_boxes': {b.name: [b.lo, b.hi] for b in setup.space.boxes},
        'train': train,
        'validation': val,
        'train_trajectories': [c.name for c in setup.train.cases],
        'validation_trajectories': [c.name for c in setup.validation.cases]
        if setup.validation else [],
        'seeds': {'train': list(setup.train.seeds),
                  'validation': list(setup.validation.seeds) if setup.validation else []},
        'starts': [list(s) for s in setup.train.starts],
        'delays_steps': list(setup.train.delays),
        'disturbance': {k: v for k, v in asdict(setup.train.disturbance).items()
                        if k != 'seed'},
        'search': {
            'optimiser': 'CMA-ES (cma package)', 'popsize': setup.popsize,
            'sigma0_unit_cube': SIGMA0, 'seed': setup.seed,
            'budget_evaluations': setup.budget_evals, 'budget_seconds': setup.budget_seconds,
            'evaluations': res.evaluations, 'generations': res.generations,
            'elapsed_s': res.elapsed, 'interrupted': res.interrupted,
            'robot_steps': res.robot_steps, 'simulate_seconds': res.sim_seconds,
            'throughput_robot_steps_per_s': rate, 'batch_size_runs': res.batch_size,
            'batching': res.batching,
            'history': [[e, _json_num(g), _json_num(b)] for e, g, b in res.history],
        },
        'notes': setup.notes,
    }
    setup.out.mkdir(parents=True, exist_ok=True)
    (setup.out / 'tuned.yaml').write_text(tuned_yaml(setup, tuned, res.interrupted))
    (setup.out / 'summary.json').write_text(json.dumps(summary, indent=2, allow_nan=False)
                                            + '\n')
    figs = report.figures(setup.out, summary, train_runs, val_runs)
    (setup.out / 'report.md').write_text(report.markdown(summary, figs))
    return summary
