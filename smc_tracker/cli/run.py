"""
``smc-tracker run``: the nodes as separate processes over DDS, recorded to a bag.

Starts, as a launch file would, ``bag_recorder`` first, then ``smc_controller``
and ``reference_publisher``, and ``sim_robot`` last (each ``python -m
smc_tracker.ros.<module> --ros-args --params-file <config> -p ...``): the robot
makes time go (the reference starts at its first odometry), so by then every
reader of the run's topics is on the graph. It shows progress, stops at the end (the
reference says it is finished, or ``--duration`` is reached) or on Ctrl-C
(SIGINT to every node, the recorder last; SIGTERM, then SIGKILL to a node
that does not exit), and prints the run's metrics computed from the bag (the
keys of ``smc-tracker simulate --json``).

With no arguments: the package's ``config/smc_tracker.yaml`` (the paper's
Condition 2 with the proposed law). DDS: localhost discovery only; the domain
is ``--domain-id``, else the environment's ``ROS_DOMAIN_ID``, else a free one.
``--initial-pose X,Y,THETA`` starts the simulated robot there (its
parameters ``initial.x``, ``initial.y``, ``initial.theta``; every robot of a
fleet).

With ``--robots N`` the robots' nodes run in one ``fleet`` process
(``smc_tracker.ros.fleet``: namespaces ``robot1`` ... ``robotN``, under
``--namespace`` if given) and the recorder in its own; every robot's topics go
to the one bag, and the metrics are printed per robot (``--json``: one object
per namespace). ``--trajectories A,B`` gives the robots their trajectories in
turn. ``/diagnostics`` is recorded in every run.

``--robot physical`` runs ``physical_robot`` (MuJoCo physics, encoder
odometry; its ``physical_robot`` section of the config) in the robot's place,
in the config's input mode, and records its ``ground_truth`` too.

This module is the command line only (options, output); the run itself is
``smc_tracker.launcher``'s, which other code calls in-process.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Sequence

from smc_tracker.analysis.metrics_text import format_metrics, json_metrics, write_metrics_json
from smc_tracker.cli import options
from smc_tracker.errors import BadBagError, BadInputError
from smc_tracker.launcher import GraphSpec, plan_graph, run_plan
from smc_tracker.launcher.bag import metrics_of_bag
from smc_tracker.launcher.graph import ROBOTS

__all__ = ['add_arguments', 'main', 'SHARED']

# the option groups of smc_tracker.cli.options this command has
SHARED = ('trajectory', 'controller', 'initial_pose')


def add_arguments(parser: argparse.ArgumentParser, shared: bool = True) -> None:
    """Options of ``smc-tracker run`` (``shared``: with the groups of :data:`SHARED` too)."""
    if shared:
        options.add_groups(parser, SHARED)
    parser.add_argument('--config', metavar='FILE.yaml', default=None,
                        help='parameter file (default: the package config/smc_tracker.yaml)')
    parser.add_argument('--duration', metavar='S', type=float, default=None,
                        help='run length after the start [s] (default: the trajectory)')
    parser.add_argument('--bag', metavar='DIR', default=None,
                        help='bag directory to create (default bags/run-<timestamp>)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default mcap, as Jazzy rosbag2)')
    parser.add_argument('--json', metavar='OUT.json', default=None,
                        help='write the metrics as JSON (keys of core.metrics.METRIC_KEYS)')
    parser.add_argument('--namespace', metavar='NS', default='',
                        help='run the nodes in this namespace (topics become /NS/...)')
    parser.add_argument('--domain-id', metavar='N', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a free one)')
    parser.add_argument('--lockstep', action='store_true',
                        help='deterministic run on simulation time: the robot steps once the '
                             'command for the step has arrived (equals the offline simulation)')
    parser.add_argument('--robots', metavar='N', type=int, default=None,
                        help='N robots (namespaces robot1..robotN) in one fleet process, the '
                             'recorder in its own (default: one robot, a process per node)')
    parser.add_argument('--trajectories', metavar='T,T', default=None,
                        help='with --robots: the trajectories of the robots, in turn')
    parser.add_argument('--rt-priority', metavar='N', type=int, default=0,
                        help='run the control loop (controller, reference publisher, robot; '
                             'the fleet) under SCHED_FIFO at priority N (1-99), so that other '
                             'work on the machine cannot delay a command past the next '
                             'control period; 0 = normal scheduling (default). Needs root, '
                             'CAP_SYS_NICE or an rtprio limit (README: real-time scheduling)')
    parser.add_argument('--robot', choices=tuple(ROBOTS), default='sim',
                        help="sim: sim_robot (the controller's own model); physical: "
                             'physical_robot (MuJoCo, encoder odometry, ground_truth)')
    parser.add_argument('--managed', action='store_true',
                        help='smc_controller as a lifecycle node (managed: true), configured '
                             'and activated here before the robot starts (one robot)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')


class _Progress:
    """Progress lines on stdout: rewritten in place on a terminal, one a line otherwise."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stdout.isatty()

    def __call__(self, kind: str, text: str) -> None:
        if kind == 'interrupted':
            print('\n' + text, file=sys.stderr, flush=True)
        elif self.quiet:
            return
        elif kind == 'progress':
            print(('\r' + text) if self.tty else text, end='' if self.tty else '\n', flush=True)
        else:
            print(('\r' if self.tty else '') + text, flush=True)


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker run``; returns the exit code."""
    if args.json is not None and not str(args.json).strip():
        msg = f'--json needs a path, got {args.json!r}'
        raise BadInputError(msg)
    plan = plan_graph(GraphSpec.from_namespace(args))
    rt = plan.spec.rt_priority
    sched = f', SCHED_FIFO {rt}' if rt else ''
    print(f'smc-tracker run: {plan.label}, {plan.duration:g} s, domain {plan.domain_id}{sched}, '
          f'config {plan.config}', flush=True)
    print(f'bag: {plan.bag}', flush=True)
    result = run_plan(plan, _Progress(args.quiet))
    bag = result.bag
    print('nodes stopped: ' + ', '.join(f'{n} {c}' for n, c in result.codes.items()),
          flush=True)
    if result.failed:
        print(f'smc-tracker run: error: {result.failed}', file=sys.stderr)
        return 1
    if not bag.exists():
        print(f'smc-tracker run: error: no bag at {bag}', file=sys.stderr)
        return 1
    robots = plan.namespaces or [plan.spec.namespace]
    try:
        per_robot = {ns: metrics_of_bag(bag, ns, plan.duration) for ns in robots}
    except BadBagError as exc:
        if not result.interrupted:
            raise
        print(f'interrupted before the run produced data; no metrics ({exc})', file=sys.stderr)
        return 130
    if plan.namespaces:
        for ns, m in per_robot.items():
            print(format_metrics(m, title=f'metrics of /{ns} from {bag}'))
        if args.json:
            Path(args.json).write_text(json.dumps(
                {ns: json_metrics(m) for ns, m in per_robot.items()}, indent=2,
                allow_nan=False) + '\n')
    else:
        metrics = per_robot[plan.spec.namespace]
        print(format_metrics(metrics, title=f'metrics from {bag}'))
        if args.json:
            write_metrics_json(args.json, metrics)
    if result.bad_codes:
        print('smc-tracker run: warning: nodes exited with errors: '
              + ', '.join(f'{n} {c}' for n, c in result.bad_codes.items()), file=sys.stderr)
        return 1
    return 130 if result.interrupted else 0


def _main_argv(argv: Sequence[str] | None = None) -> int:
    from smc_tracker.cli.main import main as cli_main
    return cli_main(['run', *(sys.argv[1:] if argv is None else argv)])


if __name__ == '__main__':
    sys.exit(_main_argv())
