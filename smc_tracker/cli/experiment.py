"""
``smc-tracker experiment``: the paper's section 4 as a report.

Condition 1 (reference at rest at [5, 3, pi/4]) and Condition 2 (the
'complicated line'), robot from [0, 0, 0], over N disturbance seeds, for the
reaching laws (18) sign, (20) power and (21) proposed of the regularised
``smc`` controller, the paper's surface gain lambda = 1 next to the package's
default 2 for law (21), the literal law ``smc-paper`` (the paper's gains and
lambda = 1, all three laws) and the baselines ``kanayama`` and ``smc-atan``.
Every condition runs with no actuator limits (the paper's setting) and with
the package's default limits, and under two disturbances: the paper's
Gaussian N(0, 0.5) (unbounded, so Assumption 1 fails) and the same Gaussian
truncated to |f_i| <= 0.5 < l = 0.6 (Assumption 1 holds). One batched
:func:`~smc_tracker.core.simulate.simulate` call per condition, limit setting
and disturbance. Writes ``OUT/experiment.md`` (the paper's claims beside the
same quantities measured here, with a verdict argued from the numbers, then
tables of every metric) and ``OUT/figures/*.png`` (the paper's Figs. 3-9).
Metric definitions: :mod:`smc_tracker.core.metrics`; the paper's equations and
the bounds used in the verdicts: ``docs/paper.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from smc_tracker.core.controllers import SIM_DT
from smc_tracker.core.references import condition1, condition2
from smc_tracker.errors import BadConfigError, BadInputError
from smc_tracker.experiment.cases import CASES, ROS_DEFAULT_CASES
from smc_tracker.experiment.offline import run_experiment
from smc_tracker.experiment.ros import run_ros_experiment
from smc_tracker.experiment.ros_report import max_rel_difference
from smc_tracker.params.spec import NODE_DT

__all__ = ['add_arguments', 'main']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``smc-tracker experiment``."""
    parser.add_argument('--out', metavar='DIR', required=True,
                        help='output directory: DIR/experiment.md and DIR/figures/*.png '
                             '(with --ros: DIR/ros_reproduction.md and DIR/figures_ros/*.png)')
    parser.add_argument('--seeds', metavar='N', type=int, default=None,
                        help='disturbance seeds per case (default 20; with --ros 1)')
    parser.add_argument('--dt', metavar='S', type=float, default=None,
                        help=f'control and integration step [s] (default {SIM_DT:g}; with '
                             f"--ros the config's, {NODE_DT:g})")
    parser.add_argument('--duration-scale', metavar='X', type=float, default=1.0,
                        help='run each condition for X times its duration (default 1)')
    ros = parser.add_argument_group(
        '--ros', 'the report from bags of ROS runs: each case and seed is one '
        '`smc-tracker run --lockstep` (the nodes over DDS, localhost), measured by the '
        'analyze code and set beside the offline simulation of the same configuration')
    ros.add_argument('--ros', action='store_true',
                     help='run the cases as lockstep ROS runs (about 1x real time each)')
    ros.add_argument('--cases', nargs='+', metavar='KEY', default=None,
                     help=f'cases of --ros (default: {" ".join(ROS_DEFAULT_CASES)}; all: every '
                          f'case: {" ".join(c.key for c in CASES)}); Condition 1 runs those '
                          'with law (21)')
    ros.add_argument('--conditions', nargs='+', choices=('condition1', 'condition2'),
                     default=['condition1', 'condition2'], help='conditions of --ros')
    ros.add_argument('--limits', choices=('on', 'off'), default='on',
                     help="actuator limits of --ros: on = the experiment's "
                          '(LimitParams.experiment, the default), '
                          "off = none (the paper's setting)")
    ros.add_argument('--config', metavar='FILE.yaml', default=None,
                     help='base parameter file of --ros (default: the package config)')
    ros.add_argument('--bags', metavar='DIR', default=None,
                     help='where --ros writes its bags, configs and logs (default DIR/ros_bags)')
    ros.add_argument('--domain-id', metavar='N', type=int, nargs='+', default=None,
                     help='ROS_DOMAIN_ID of the --ros runs; with several, the runs take them in '
                          'turn, so that a run never meets the endpoints of the run just before '
                          'it (default: $ROS_DOMAIN_ID, else a free one)')
    # for tests: cut both conditions to this many seconds
    parser.add_argument('--test-duration', type=float, default=None, help=argparse.SUPPRESS)


def _timing_words(dt: float, default_dt: float, scale: float, td: float | None) -> str:
    """Return the ``--dt``, ``--duration-scale``, ``--test-duration`` words a report names."""
    words = ''
    if dt != default_dt:
        words += f' --dt {dt:g}'
    if scale != 1.0:
        words += f' --duration-scale {scale:g}'
    if td is not None:
        words += f' --test-duration {td:g}'
    return words


def _main_ros(args: argparse.Namespace, out: Path, scale: float, td: float | None) -> int:
    from smc_tracker.launcher.params import find_config
    from smc_tracker.launcher.system import pick_domain_id
    by_key = {c.key: c for c in CASES}
    keys = list(args.cases or ROS_DEFAULT_CASES)
    if keys == ['all']:
        keys = list(by_key)
    bad = [k for k in keys if k not in by_key]
    if bad:
        msg = f'--cases: unknown {", ".join(bad)}; valid: all, {", ".join(by_key)}'
        raise BadInputError(msg)
    base = Path(args.config) if args.config else find_config()
    if not base.is_file():
        msg = f'--config: file {str(base)!r} does not exist'
        raise BadConfigError(msg)
    conds = {'condition1': condition1(), 'condition2': condition2()}
    durations = {k: (td if td is not None else scale * float(v.duration))
                 for k, v in conds.items()}
    domains = list(args.domain_id) if args.domain_id else [pick_domain_id(None)]
    for d in domains:
        pick_domain_id(d)  # range check
    bags = Path(args.bags) if args.bags else out / 'ros_bags'
    command = f'smc-tracker experiment --ros --out {args.out} --seeds {args.seeds}'
    if args.cases:
        command += ' --cases ' + ' '.join(args.cases)
    if list(args.conditions) != ['condition1', 'condition2']:
        command += ' --conditions ' + ' '.join(args.conditions)
    if args.limits != 'on':
        command += f' --limits {args.limits}'
    command += _timing_words(args.dt, NODE_DT, scale, td)
    if args.config:
        command += f' --config {args.config}'
    if args.bags:
        command += f' --bags {args.bags}'
    command += ' --domain-id ' + ' '.join(map(str, domains))
    try:
        path, runs = run_ros_experiment(out, bags, [by_key[k] for k in keys], args.conditions,
                                        args.seeds, args.dt, durations, args.limits == 'off',
                                        base, domains, command)
    except OSError as exc:
        msg = f'--out / --bags: cannot write: {exc}'
        raise BadInputError(msg) from None
    except RuntimeError as exc:
        print(f'smc-tracker experiment --ros: error: {exc}', file=sys.stderr)
        return 1
    print(f'wrote {path} and {out / "figures_ros"}/ (bags in {bags}); largest relative '
          f'difference bag vs offline: {max_rel_difference(runs):.2e}')
    return 0


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker experiment``; returns the exit code."""
    ros_mode = bool(getattr(args, 'ros', False))
    if args.seeds is None:
        args.seeds = 1 if ros_mode else 20
    if args.dt is None:
        args.dt = NODE_DT if ros_mode else SIM_DT
    if args.seeds < 1:
        msg = f'--seeds must be an integer >= 1, got {args.seeds}'
        raise BadInputError(msg)
    if not (math.isfinite(args.dt) and 0.0 < args.dt <= 0.01):
        msg = f'--dt must be in (0, 0.01] [s], got {args.dt!r}'
        raise BadInputError(msg)
    scale = float(getattr(args, 'duration_scale', 1.0))
    if not (math.isfinite(scale) and scale > 0.0):
        msg = f'--duration-scale must be a finite number > 0, got {scale!r}'
        raise BadInputError(msg)
    td = args.test_duration
    if td is not None and not (math.isfinite(td) and td > 10 * args.dt):
        msg = f'--test-duration must be > 10 dt [s], got {td!r}'
        raise BadInputError(msg)
    if not str(args.out).strip():
        msg = f'--out needs a directory, got {args.out!r}'
        raise BadInputError(msg)
    out = Path(args.out)
    if ros_mode:
        return _main_ros(args, out, scale, td)
    command = f'smc-tracker experiment --out {args.out} --seeds {args.seeds}'
    command += _timing_words(args.dt, SIM_DT, scale, td)
    try:
        path = run_experiment(out, args.seeds, args.dt, td, command, scale)
    except OSError as exc:
        msg = f'--out: cannot write into {str(out)!r}: {exc.strerror}'
        raise BadInputError(msg) from None
    print(f'wrote {path} and {out / "figures"}/')
    return 0
