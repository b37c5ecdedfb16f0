"""
``smc-tracker simulate``: one offline closed-loop run; prints its metrics.

The run is the batch of one of :func:`smc_tracker.core.simulate.simulate`.
Options given on the command line override those of ``--config``. A run that
diverges (the paper's literal law, ``--controller smc-paper``, can) stops at
the first non-finite value and is reported with ``finite: false`` and the
time it happened; that is a result, not an error (exit code 0). Bad input
raises :class:`~smc_tracker.errors.BadInputError` (a bad ``--config``:
:class:`~smc_tracker.errors.BadConfigError`) naming the option (exit code 2).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import math
from typing import Any

import numpy as np

from smc_tracker import params as config
from smc_tracker.analysis.metrics_text import format_metrics, write_metrics_json
from smc_tracker.cli import options
from smc_tracker.core.controllers import ControllerParams, LimitParams
from smc_tracker.core.disturbance import DISTRIBUTIONS, DisturbanceParams
from smc_tracker.core.metrics import Metrics, metrics_of_run
from smc_tracker.core.records import RunRecord
from smc_tracker.core.references import Trajectory
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.errors import BadInputError
from smc_tracker.params.inputs import load_config, make_trajectory, parse_pose

__all__ = ['TRAJECTORIES', 'Setup', 'add_arguments', 'main', 'build_setup', 'run_setup']

TRAJECTORIES = config.TRAJECTORIES
# the option groups of smc_tracker.cli.options this command has
SHARED = ('trajectory', 'controller', 'initial_pose')


@dataclass(frozen=True)
class Setup:
    """Everything one offline run needs."""

    trajectory: Trajectory
    trajectory_name: str
    spec: RunSpec
    duration: float   # [s]
    dt: float         # [s]

    def label(self) -> str:
        """Short human-readable description of the run."""
        p = self.spec.params
        law = f' law={p.law}' if p.controller != 'kanayama' else ''
        lim = ' limits=off' if p.limits == LimitParams.off() else ''
        d = self.spec.disturbance
        kind = '' if d.distribution == 'gaussian' else f' {d.distribution}(bound={d.bound:g})'
        dist = f' seed={d.seed}{kind}' if d.enabled else ' no-disturbance'
        lam = f' lambda={p.lambda1:g}' if p.controller != 'kanayama' else ''
        return f'{self.trajectory_name}: {p.controller}{law}{lam}{lim}{dist} dt={self.dt:g}s'


def add_arguments(parser: argparse.ArgumentParser, shared: bool = True) -> None:
    """Options of ``smc-tracker simulate`` (``shared``: with the groups of :data:`SHARED` too)."""
    if shared:
        options.add_groups(parser, SHARED)
    parser.add_argument('--duration', metavar='S', type=float, default=None,
                        help='simulated time [s] (default: the trajectory duration); at most '
                             f'{MAX_STEPS} steps of --dt')
    parser.add_argument('--dt', metavar='S', type=float, default=None,
                        help='control and integration step [s] (default 0.001), in '
                             f'[{DT_RANGE[0]:g}, {DT_RANGE[1]:g}]')
    parser.add_argument('--seed', metavar='N', type=int, default=None,
                        help='disturbance seed (default 0)')
    parser.add_argument('--no-disturbance', action='store_true',
                        help='switch the disturbance f off')
    parser.add_argument('--disturbance', choices=DISTRIBUTIONS, default=None,
                        help='distribution of f: gaussian N(0, 0.5) (the paper, unbounded; '
                             'default), truncated (N(0, 0.5) restricted to |f_i| <= bound) or '
                             'uniform U(-bound, bound); the bounded ones satisfy Assumption 1')
    parser.add_argument('--disturbance-bound', metavar='F', type=float, default=None,
                        help='bound f_m [m/s^2, rad/s^2] of truncated and uniform (default 0.5, '
                             'below the robust gain l = 0.6)')
    parser.add_argument('--limits-off', action='store_true',
                        help="no actuator limits (the paper's experiments have none)")
    parser.add_argument('--config', metavar='FILE.yaml', default=None,
                        help='parameter file (smc_tracker.params); options override it')
    parser.add_argument('--json', metavar='OUT.json', default=None,
                        help='write the metrics as JSON (core.metrics.METRIC_KEYS and the '
                             'per-segment lists SEGMENT_KEYS; schema_version 2)')
    parser.add_argument('--plot', metavar='DIR', default=None,
                        help='write PNG figures (XY, errors, surfaces, controls) into DIR')


MAX_STEPS = 1_000_000          # steps of one run (--duration / --dt): about 0.8 GB of records
DT_RANGE = (1e-6, 0.1)         # [s] --dt: the core's smallest step, the largest offline step


def build_setup(args: argparse.Namespace) -> Setup:
    """Merge ``--config`` (if any) and the command-line options into one run."""
    cfg = load_config(args.config) if args.config else None
    params: ControllerParams = cfg.controller if cfg is not None else ControllerParams()
    dist: DisturbanceParams = cfg.disturbance if cfg is not None else DisturbanceParams()
    robot = getattr(cfg, 'robot', None)
    if robot is not None and robot != params.robot:
        params = params.with_(robot=robot)
    if args.waypoints and args.trajectory not in (None, 'waypoints'):
        msg = ('--waypoints is only used with --trajectory waypoints, '
               f'got --trajectory {args.trajectory}')
        raise BadInputError(msg)
    traj_name = args.trajectory or ('waypoints' if args.waypoints else None)
    if traj_name is not None:
        trajectory = make_trajectory(traj_name, args.waypoints)
        default_duration = float(trajectory.duration)
    elif cfg is not None:
        trajectory = cfg.trajectory
        traj_name = str(getattr(cfg, 'trajectory_name', 'config'))
        default_duration = float(getattr(cfg, 'duration', None) or trajectory.duration)
    else:
        msg = (f'--trajectory is required (one of {", ".join(TRAJECTORIES)}) '
               'unless --config gives one')
        raise BadInputError(msg)
    duration = args.duration if args.duration is not None else default_duration
    if not (math.isfinite(duration) and duration > 0.0):
        msg = f'--duration must be a finite number > 0 [s], got {duration!r}'
        raise BadInputError(msg)
    dt = args.dt if args.dt is not None else float(getattr(cfg, 'dt', None) or 0.001)
    if not (math.isfinite(dt) and DT_RANGE[0] <= dt <= DT_RANGE[1]):
        msg = f'--dt must be in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] [s], got {dt!r}'
        raise BadInputError(msg)
    if dt > duration:
        msg = f'--dt ({dt} s) must not exceed --duration ({duration} s)'
        raise BadInputError(msg)
    steps = duration / dt
    if steps > MAX_STEPS:
        msg = (f'--duration {duration:g} s at --dt {dt:g} s is {steps:.4g} steps, more than '
               f'{MAX_STEPS} (the bound of one offline run); shorten --duration or raise --dt')
        raise BadInputError(msg)
    over: dict[str, Any] = {'dt': dt}
    if args.controller is not None:
        over['controller'] = args.controller
        # smc-paper: the paper's lambda = 1 unless the config file gave lambda explicitly
        explicit = getattr(cfg, 'explicit', {}).get('smc_controller', ()) if cfg else ()
        over.update(config.controller_defaults(args.controller, explicit))
    if args.law is not None:
        over['law'] = args.law
    if args.limits_off:
        over['limits'] = LimitParams.off()
    try:
        params = params.with_(**over)
    except ValueError as exc:   # the core's own checks of the combination
        msg = f'the controller parameters are not valid: {exc}'
        raise BadInputError(msg) from None
    if args.seed is not None:
        if args.seed < 0:
            msg = f'--seed must be an integer >= 0, got {args.seed}'
            raise BadInputError(msg)
        dist = replace(dist, seed=args.seed)
    if args.no_disturbance:
        dist = replace(dist, enabled=False)
    if args.disturbance is not None:
        dist = replace(dist, distribution=args.disturbance)
    if args.disturbance_bound is not None:
        if not (math.isfinite(args.disturbance_bound) and args.disturbance_bound > 0.0):
            msg = ('--disturbance-bound must be a finite number > 0 [m/s^2, rad/s^2], '
                   f'got {args.disturbance_bound!r}')
            raise BadInputError(msg)
        dist = replace(dist, bound=args.disturbance_bound)
    if args.initial_pose is not None:
        pose = parse_pose(args.initial_pose)
    else:
        cfg_pose = getattr(cfg, 'initial_pose', None) or (0.0, 0.0, 0.0)
        pose = (float(cfg_pose[0]), float(cfg_pose[1]), float(cfg_pose[2]))
    vel = getattr(cfg, 'initial_velocity', None) or (0.0, 0.0)
    spec = RunSpec(params=params, initial_pose=pose,
                   initial_velocity=(float(vel[0]), float(vel[1])), disturbance=dist)
    return Setup(trajectory, traj_name, spec, float(duration), float(dt))


def run_setup(setup: Setup) -> tuple[RunRecord, Metrics]:
    """Simulate one setup; returns (its run, its metrics)."""
    with np.errstate(all='ignore'):  # a diverging run is detected and reported, not warned
        res = simulate(setup.trajectory, [setup.spec], setup.duration, setup.dt)
        run = res.run(0)
        metrics = metrics_of_run(run, setup.spec.params)
    return run, metrics


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker simulate``; returns the exit code."""
    setup = build_setup(args)
    for opt, val in (('--json', args.json), ('--plot', args.plot)):
        if val is not None and not str(val).strip():
            msg = f'{opt} needs a path, got {val!r}'
            raise BadInputError(msg)
    run, metrics = run_setup(setup)
    print(format_metrics(metrics, title=setup.label()))
    if not metrics['finite']:
        print(f'the run diverged: first non-finite value at t = {metrics["diverged_at_s"]:.4f} s'
              ' (simulation stopped there)')
    if args.json:
        write_metrics_json(args.json, metrics)
    if args.plot:
        from smc_tracker.analysis.plotting import save_run_figures
        try:
            paths = save_run_figures(args.plot, run, label=setup.label())
        except OSError as exc:
            msg = f'--plot: cannot write into {str(args.plot)!r}: {exc.strerror}'
            raise BadInputError(msg) from None
        print('figures: ' + ', '.join(str(p) for p in paths))
    return 0
