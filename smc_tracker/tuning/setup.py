"""
A tune checked and set up: what is searched, on which trajectories, how it is scored.

:func:`build_setup` turns the options of ``smc-tracker tune``
(:mod:`smc_tracker.cli.tune`) into a :class:`TuneSetup`: the base controller
of ``--config`` at the control period, the search space, the training and
held-out validation scenarios (built-in trajectories, waypoint CSVs, the
reference of a bag), the weights and the budget. Every option is checked
(BadInputError / BadBagError naming the bad one); nothing is written.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
from pathlib import Path
import shlex
import sys
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import load_waypoints_csv
from smc_tracker.errors import BadBagError, BadInputError
from smc_tracker.params.inputs import load_config, make_trajectory
from smc_tracker.tuning.batch import Case, Scenario
from smc_tracker.tuning.objective import parse_aggregate, Weights
from smc_tracker.tuning.space import build_space, ParamSpace, parse_range

__all__ = ['TuneSetup', 'build_setup', 'trajectory_case', 'bag_case', 'BUILTINS',
           'DEFAULT_TRAIN', 'VALIDATION_SEED_OFFSET', 'DEFAULT_POPSIZE', 'MAX_DELAY']

BUILTINS = ('condition1', 'condition2', 'circle', 'figure8')
DEFAULT_TRAIN = ('condition2', 'circle', 'figure8')
VALIDATION_SEED_OFFSET = 1000   # validation runs use seeds 1000.. (held out from the tune)
DEFAULT_POPSIZE = 32            # candidates per batch (CMA-ES's default is 4 + 3 ln n)
MAX_DELAY = 100                 # [control periods] largest --delays value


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


def trajectory_case(spec: str, option: str, duration: float | None,
                    csv_only: bool = False) -> Case:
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


def bag_case(path: str, duration: float | None) -> Case:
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
        train.append(trajectory_case(n, '--trajectory', args.duration))
    for p in args.waypoints or []:
        train.append(trajectory_case(p, '--waypoints', args.duration, csv_only=True))
    for p in args.bag or []:
        train.append(bag_case(p, args.duration))
    val = [trajectory_case(p, '--validate', args.duration) for p in (args.validate or [])]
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
