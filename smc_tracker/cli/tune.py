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
import sys

from smc_tracker.core.controllers import LAWS
from smc_tracker.tuning.objective import TERMS
from smc_tracker.tuning.outputs import objective_text, write_outputs
from smc_tracker.tuning.search import run_search
from smc_tracker.tuning.setup import (build_setup, BUILTINS, DEFAULT_POPSIZE, DEFAULT_TRAIN,
                                      VALIDATION_SEED_OFFSET)

__all__ = ['add_arguments', 'main']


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
    print('objective: ' + objective_text(setup))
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
