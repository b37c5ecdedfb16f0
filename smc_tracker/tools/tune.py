"""
``smc-tracker tune``: gains for a given robot and trajectories, from batched simulation.

CMA-ES (the ``cma`` package) searches the gains of ``--controller`` (smc or
kanayama) inside boxes that lie within the parameter schema's ranges; every
population is simulated in one batch (candidates x trajectories x seeds x
starts) at the control period ``--dt`` the robot will run (ControllerParams.dt
is set to that step; a mismatch is refused). The objective (printed at the
start, and in the report) weighs tracking error, chattering, control effort
and time at saturation; diverged runs and broken limits are infeasible.
Held-out ``--validate`` trajectories (run with held-out disturbance seeds)
check the result. Writes ``DIR/tuned.yaml`` (node parameter format: only the
tuned keys, plus the controller they belong to), ``DIR/summary.json`` and
``DIR/report.md`` with figures. Ctrl-C stops the search, keeps the best so
far and writes the outputs. Bad input (an unknown parameter, a range outside
the schema, an unreadable trajectory file, a budget of 0) exits 2 and writes
nothing.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import shlex
import sys
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams, LAWS
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import load_waypoints_csv
from smc_tracker.errors import BadBagError, BadInputError
from smc_tracker.tools.common import load_config, make_trajectory
from smc_tracker.tuning.batch import BatchEvaluator, CandidateResult, Case, Scenario
from smc_tracker.tuning.objective import (aggregate_runs, CHATTERING_MEASURE, parse_aggregate,
                                          TERMS, VELOCITY_TOLERANCE, Weights)
from smc_tracker.tuning.search import run_search, SearchResult, SIGMA0
from smc_tracker.tuning.space import build_space, ParamSpace, parse_range

__all__ = ['add_arguments', 'main', 'TuneSetup', 'build_setup', 'run_search', 'format_yaml_value',
           'tuned_yaml', 'BUILTINS', 'DEFAULT_TRAIN', 'VALIDATION_SEED_OFFSET']

BUILTINS = ('condition1', 'condition2', 'circle', 'figure8')
DEFAULT_TRAIN = ('condition2', 'circle', 'figure8')
VALIDATION_SEED_OFFSET = 1000   # validation runs use seeds 1000.. (held out from the tune)
DEFAULT_POPSIZE = 32            # candidates per batch (CMA-ES's default is 4 + 3 ln n)
MAX_DELAY = 100                 # [control periods] largest --delays value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``smc-tracker tune``."""
    parser.add_argument('--controller', choices=('smc', 'kanayama'), default=None,
                        help="controller to tune (default: the config's, else smc)")
    parser.add_argument('--law', choices=LAWS, default=None,
                        help="reaching law of smc (default: the config's, else proposed)")
    parser.add_argument('--trajectory', nargs='+', metavar='NAME', default=None,
                        help=f'built-in trajectories to tune on ({", ".join(BUILTINS)}); '
                             f'default {" ".join(DEFAULT_TRAIN)} unless --waypoints is given')
    parser.add_argument('--waypoints', nargs='+', metavar='CSV', default=None,
                        help='waypoint CSVs (header t,x,y[,theta]) to tune on')
    parser.add_argument('--bag', nargs='+', metavar='BAG', default=None,
                        help='rosbag2 bags whose recorded reference to tune on')
    parser.add_argument('--validate', nargs='+', metavar='CSV|NAME', default=None,
                        help='held-out validation trajectories: waypoint CSVs or built-in names')
    parser.add_argument('--config', metavar='FILE.yaml', default=None,
                        help='parameter file: robot, limits, law, disturbance model, control '
                             'period (smc_tracker/params/schema.py)')
    parser.add_argument('--dt', metavar='S', type=float, default=None,
                        help="control period = simulation step [s] (default: the config's "
                             'smc_controller dt, else 0.01 = 100 Hz)')
    parser.add_argument('--duration', metavar='S', type=float, default=None,
                        help="length of every run [s] (default: each trajectory's own)")
    parser.add_argument('--seeds', metavar='N', type=int, default=4,
                        help='disturbance seeds per trajectory and start (default 4)')
    parser.add_argument('--starts', nargs='+', metavar='DX,DY,DTH', default=None,
                        help='start offsets from the reference pose at t = 0 in its frame '
                             '[m, m, rad] (default 0,0,0: on the reference, at rest)')
    parser.add_argument('--delays', nargs='+', metavar='D', type=int, default=None,
                        help='actuation delays in control periods, each run like the seeds '
                             '(the torques computed at step k act from step k + D; default 0; '
                             'e.g. --delays 0 1 for gains that hold with a one-period latency)')
    parser.add_argument('--no-disturbance', action='store_true',
                        help='switch the disturbance off (then --seeds is 1)')
    parser.add_argument('--budget', metavar='N|Ts', default='1000',
                        help='evaluations (candidates), or seconds with a trailing s '
                             '(e.g. 120s); default 1000')
    parser.add_argument('--popsize', metavar='N', type=int, default=DEFAULT_POPSIZE,
                        help=f'CMA-ES population = candidates per batch (default '
                             f'{DEFAULT_POPSIZE})')
    parser.add_argument('--seed', metavar='S', type=int, default=0,
                        help='seed of the optimiser (default 0)')
    parser.add_argument('--tune', nargs='+', metavar='NAME', default=None,
                        help='gains to tune (default: the gains of the controller and law)')
    parser.add_argument('--range', nargs='+', metavar='NAME=LO:HI', default=None,
                        dest='ranges', help='search box of a tuned gain (inside the schema range)')
    parser.add_argument('--weight', nargs='+', metavar='TERM=W', default=None,
                        help=f'objective weights; terms: {", ".join(TERMS)}')
    parser.add_argument('--aggregate', default='worst', metavar='worst|mean|Q',
                        help='over seeds x starts: worst (default), mean or a quantile Q')
    parser.add_argument('--max-final-error', metavar='M', type=float, default=1.0,
                        help='a run ending farther than this from the reference [m] is '
                             'infeasible (default 1.0)')
    parser.add_argument('--out', metavar='DIR', required=True,
                        help='output directory (tuned.yaml, summary.json, report.md)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


@dataclass
class TuneSetup:
    """A checked tune: what is searched, on what, how it is scored."""

    base: ControllerParams
    space: ParamSpace
    train: Scenario
    validation: Scenario | None
    weights: Weights
    aggregate: str | float
    max_final_error: float
    budget_evals: int | None
    budget_seconds: float | None
    popsize: int
    seed: int
    out: Path
    command: str
    notes: list[str] = field(default_factory=list)


def _parse_budget(text: str) -> tuple[int | None, float | None]:
    t = str(text).strip()
    if t.endswith('s'):
        try:
            sec = float(t[:-1])
        except ValueError:
            sec = math.nan
        if not (math.isfinite(sec) and sec > 0.0):
            msg = f'--budget must be evaluations >= 1 or seconds > 0 (Ts), got {text!r}'
            raise BadInputError(msg)
        return None, sec
    try:
        n = int(t)
    except ValueError:
        n = 0
        if not t.lstrip('-').isdigit():
            msg = f'--budget must be a number of evaluations >= 1 or seconds (Ts), got {text!r}'
            raise BadInputError(msg) from None
    if n < 1:
        msg = f'--budget must be at least 1 evaluation, got {text!r}'
        raise BadInputError(msg)
    return n, None


def _parse_start(text: str) -> tuple[float, float, float]:
    parts = text.split(',')
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        msg = f'--starts: each start must be DX,DY,DTH (three finite numbers), got {text!r}'
        raise BadInputError(msg)
    return vals[0], vals[1], vals[2]


def _builtin(name: str) -> Any:
    return make_trajectory(name)


def _case(spec: str, option: str, duration: float | None, csv_only: bool = False) -> Case:
    """Build a case from a built-in name or a waypoint CSV path."""
    if not csv_only and spec in BUILTINS:
        traj = _builtin(spec)
        name = spec
    else:
        if spec == 'waypoints' or (not csv_only and not spec.lower().endswith('.csv')
                                   and not Path(spec).exists()):
            msg = (f'{option}: {spec!r} is neither a built-in trajectory '
                   f'({", ".join(BUILTINS)}) nor a waypoint CSV file')
            raise BadInputError(msg)
        try:
            traj = load_waypoints_csv(spec)
        except ValueError as exc:
            msg = f'{option}: {exc}'
            raise BadInputError(msg) from None
        name = Path(spec).stem
    dur = float(duration) if duration is not None else float(traj.duration)
    if not dur > 0.0:
        msg = f'{option}: trajectory {spec!r} has no duration; give --duration'
        raise BadInputError(msg)
    return Case(name, traj, dur)


def _bag_case(path: str, duration: float | None) -> Case:
    """Build a case from the reference recorded in a bag (its points, by time from start)."""
    from smc_tracker.core.references import Reference
    from smc_tracker.core.trajectory import SampledTrajectory
    from smc_tracker.bag.read import read_run
    try:
        run = read_run(path, state=None)
    except ValueError as exc:
        msg = f'--bag: {exc}'
        raise BadBagError(msg) from None
    if len(run.ref_t) < 2:
        msg = f'--bag {path!r}: fewer than 2 reference points recorded'
        raise BadBagError(msg)
    t = run.ref_t - run.t0   # [s] time from the run start
    pts: list[Reference] = []
    for i in np.argsort(t, kind='stable'):
        if pts and not t[i] > pts[-1].t:
            continue   # a repeated stamp: keep the first
        pts.append(Reference(float(t[i]), *map(float, run.ref_pose[i]),
                             *map(float, run.ref_vel[i]), *map(float, run.ref_accel[i])))
    if pts[0].t != 0.0:   # time from the first recorded point
        t0 = pts[0].t
        pts = [p._replace(t=p.t - t0) for p in pts]
    try:
        traj = SampledTrajectory.from_points(pts, what=f'reference of bag {path!r}')
    except ValueError as exc:
        msg = f'--bag: {exc}'
        raise BadBagError(msg) from None
    dur = float(duration) if duration is not None else float(traj.duration)
    return Case(Path(path).name or 'bag', traj, dur)


def _unique(cases: list[Case]) -> tuple[Case, ...]:
    seen: dict[str, int] = {}
    out = []
    for c in cases:
        n = seen.get(c.name, 0)
        seen[c.name] = n + 1
        out.append(c if n == 0 else Case(f'{c.name}_{n + 1}', c.trajectory, c.duration))
    return tuple(out)


def build_setup(args: argparse.Namespace, argv: Sequence[str] | None = None) -> TuneSetup:
    """Check every option (BadInputError naming the bad one); nothing is written."""
    notes: list[str] = []
    cfg = None
    if args.config:
        cfg = load_config(args.config)
    base = cfg.controller if cfg is not None else ControllerParams()
    dist = cfg.disturbance if cfg is not None else DisturbanceParams()
    if cfg is not None and cfg.robot != base.robot:
        base = base.with_(robot=cfg.robot)   # the robot of the config is the plant
    controller = args.controller or (base.controller if base.controller in ('smc', 'kanayama')
                                     else 'smc')
    law = args.law or base.law
    cfg_dt = float(cfg.dt) if cfg is not None else None
    dt = args.dt if args.dt is not None else (cfg_dt if cfg_dt is not None else 0.01)
    if not (math.isfinite(dt) and 0.0 < dt <= 0.1):
        msg = f'--dt must be in (0, 0.1] [s], got {dt!r}'
        raise BadInputError(msg)
    if cfg_dt is not None and args.dt is not None and cfg_dt != dt:
        msg = (f'--dt {dt} s differs from the control period dt = {cfg_dt} s of smc_controller '
               f'in {args.config}: tune at the rate the controller runs (or change the config)')
        raise BadInputError(msg)
    base = base.with_(controller=controller, law=law, dt=dt)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        msg = f'--duration must be a finite number > 0 [s], got {args.duration!r}'
        raise BadInputError(msg)
    train: list[Case] = []
    names = args.trajectory
    if names is None and not args.waypoints and not args.bag:
        names = list(DEFAULT_TRAIN)
    for n in names or []:
        if n not in BUILTINS:
            msg = (f'--trajectory: unknown trajectory {n!r}; valid: {", ".join(BUILTINS)} '
                   '(waypoint files go to --waypoints)')
            raise BadInputError(msg)
        train.append(_case(n, '--trajectory', args.duration))
    for p in args.waypoints or []:
        train.append(_case(p, '--waypoints', args.duration, csv_only=True))
    for p in args.bag or []:
        train.append(_bag_case(p, args.duration))
    val = [_case(p, '--validate', args.duration) for p in (args.validate or [])]
    if args.seeds < 1:
        msg = f'--seeds must be at least 1, got {args.seeds}'
        raise BadInputError(msg)
    if args.no_disturbance:
        dist = DisturbanceParams(enabled=False)
    elif not dist.enabled:
        notes.append('the config switches the disturbance off')
    n_seeds = args.seeds if dist.enabled else 1
    starts = tuple(_parse_start(s) for s in (args.starts or ['0,0,0']))
    budget_evals, budget_seconds = _parse_budget(args.budget)
    if args.popsize < 2:
        msg = f'--popsize must be at least 2, got {args.popsize}'
        raise BadInputError(msg)
    if args.seed < 0:
        msg = f'--seed must be an integer >= 0, got {args.seed}'
        raise BadInputError(msg)
    ranges: dict[str, tuple[float, float]] = {}
    try:
        for item in args.ranges or []:
            name, lo, hi = parse_range(item)
            ranges[name] = (lo, hi)
        space = build_space(controller, law, args.tune, ranges)
        weights = Weights.parse(args.weight)
        aggregate = parse_aggregate(str(args.aggregate))
    except ValueError as exc:  # the parsers of --range, --tune, --weight, --aggregate
        raise BadInputError(str(exc)) from None
    if not (math.isfinite(args.max_final_error) and args.max_final_error > 0.0):
        msg = f'--max-final-error must be > 0 [m], got {args.max_final_error!r}'
        raise BadInputError(msg)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        msg = f'--out: {str(out)!r} exists and is not a directory'
        raise BadInputError(msg)
    delays = tuple(args.delays) if getattr(args, 'delays', None) else (0,)
    if any(d < 0 or d > MAX_DELAY for d in delays) or len(set(delays)) != len(delays):
        msg = (f'--delays must be distinct integers in [0, {MAX_DELAY}] (control periods), '
               f'got {" ".join(map(str, delays))}')
        raise BadInputError(msg)
    seeds = tuple(range(n_seeds))
    train_sc = Scenario(_unique(train), seeds, starts, dist, dt, delays)
    val_sc = None
    if val:
        val_sc = Scenario(_unique(val), tuple(VALIDATION_SEED_OFFSET + s for s in seeds),
                          starts, dist, dt, delays)
    words = list(argv) if argv is not None else sys.argv[1:]
    cmd = 'smc-tracker ' + ' '.join(shlex.quote(str(a)) for a in words)
    return TuneSetup(base, space, train_sc, val_sc, weights, aggregate,
                     float(args.max_final_error), budget_evals, budget_seconds, args.popsize,
                     args.seed, out, cmd, notes)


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


def _objective_text(setup: TuneSetup) -> str:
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
            'text': _objective_text(setup),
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


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker tune``; returns the exit code."""
    argv = getattr(args, '_argv', None)
    setup = build_setup(args, argv)
    sc = setup.train
    quiet = bool(args.quiet)
    print(f'tuning {setup.base.controller}'
          + (f' law {setup.base.law}' if setup.base.controller != 'kanayama' else '')
          + f' at dt = {setup.base.dt:g} s on {", ".join(c.name for c in sc.cases)}; '
          f'{len(sc.seeds)} seeds x {len(sc.starts)} starts'
          + (f' x delays {" ".join(map(str, sc.delays))}' if sc.delays != (0,) else '')
          + f'; gains {", ".join(setup.space.names)}')
    if setup.validation is not None:
        print('validation (held out, seeds from '
              f'{VALIDATION_SEED_OFFSET}): {", ".join(c.name for c in setup.validation.cases)}')
    print('objective: ' + _objective_text(setup))
    res = run_search(setup, quiet=quiet)
    if res.interrupted:
        print('interrupted: keeping the best gains found so far', file=sys.stderr)
    summary = write_outputs(setup, res)
    s = summary['search']
    print(f'{s["evaluations"]} evaluations in {s["elapsed_s"]:.1f} s; simulation '
          f'{s["throughput_robot_steps_per_s"]:.3g} robot-steps/s at batches of '
          f'{s["batch_size_runs"]} runs ({s["batching"]})')
    od, ot = summary['objective_default'], summary['objective_tuned']
    print(f'objective train: default {od["train"]:.4g} -> tuned {ot["train"]:.4g}'
          if od['train'] is not None and ot['train'] is not None
          else f'objective train: default {od["train"]} -> tuned {ot["train"]}')
    if summary['validation']:
        for name, row in summary['validation']['trajectories'].items():
            print(f'validation {name}: default {row["default"]["objective"]} -> tuned '
                  f'{row["tuned"]["objective"]}  (tuned better: {row["tuned_better"]})')
    print(f'wrote {setup.out / "tuned.yaml"}, {setup.out / "summary.json"}, '
          f'{setup.out / "report.md"}')
    return 130 if res.interrupted else 0
