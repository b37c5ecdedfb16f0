"""
``smc-tracker replay``: republish a bag, or re-evaluate a controller on it.

Republish mode (default): the recorded messages are published again, raw
(the recorded CDR bytes, no deserialization), on their topics, in bag order,
with their original relative timing scaled by ``--rate`` (2 = twice as
fast). ``--topics`` selects topics (relative names match namespaced ones as
in ``analyze``); ``--loop`` starts over at the end until Ctrl-C;
``--clock`` also publishes ``/clock`` (rosgraph_msgs/Clock, best effort) with
the recorded bag time of each message, so nodes with ``use_sim_time`` follow
the replay (a ``/clock`` recorded in the bag is then not republished).
``--wait-for-subscribers S`` waits up to S seconds until every publisher has
a subscriber before the first message. QoS: the recorded offered profiles
when the bag has them (transient local / best effort kept), else reliable,
depth 10 (transient local for ``reference_path`` and ``reference_finished``).
Needs rclpy; the domain is the environment's ``ROS_DOMAIN_ID``.

Re-evaluation mode (``--reevaluate``, no rclpy): the recorded odometry and
reference (the recorded ``active_trajectory`` evaluated at each odometry stamp
when the bag has one, else the point stream interpolated at each odometry
stamp, :mod:`smc_tracker.bag.read`; printed) are fed through
``core.controllers.control`` offline (one step per odometry sample; see
:func:`smc_tracker.analysis.recompute.recompute_commands`) with the controller of
``--config`` and/or ``--controller`` / ``--law``; the result is compared with
what the bag recorded (``controller_state`` when present: torques, u, s; else
the command topic's torques). Printed per signal: max and RMS difference and
the first time [s from the run start] the difference exceeds ``--tolerance``.
Without ``--config`` the control period ``dt`` (which scales the velocity
limits) is the median odometry step of the bag, unless ``--dt`` is given.
"""

from __future__ import annotations

import argparse
import json
import math
import os

from smc_tracker.analysis.bags import bag_period, with_bag_period
from smc_tracker.analysis.reevaluate import format_reevaluation, reevaluate
from smc_tracker.bag.read import read_run
from smc_tracker.bag.republish import republish
from smc_tracker.bag.run_data import RunData
from smc_tracker.cli import options
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.errors import BadInputError
from smc_tracker.params import inputs

__all__ = ['add_arguments', 'main']

# the option groups of smc_tracker.cli.options this command has
SHARED = ('controller', 'topics')


def add_arguments(parser: argparse.ArgumentParser, shared: bool = True) -> None:
    """Options of ``smc-tracker replay`` (``shared``: with the groups of :data:`SHARED` too)."""
    if shared:
        options.add_groups(parser, SHARED)
    parser.add_argument('bag', metavar='BAG', help='bag directory or .mcap/.db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default 1.0)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='republish only these topics (default: all)')
    parser.add_argument('--loop', action='store_true', help='start over at the end')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock with the recorded time')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on every topic')
    parser.add_argument('--reevaluate', action='store_true',
                        help='feed odometry and reference through the controller offline and '
                             'compare its commands with the recorded ones (no DDS)')
    parser.add_argument('--config', metavar='FILE', help='YAML config of the controller')
    parser.add_argument('--dt', type=float, help='control period [s] (default: bag odometry)')
    parser.add_argument('--tolerance', type=float, default=1e-6,
                        help='difference reported as "over tolerance" (default 1e-6)')
    parser.add_argument('--json', metavar='OUT.json', help='write the re-evaluation as JSON')


def _params(args: argparse.Namespace, run: RunData) -> ControllerParams:
    if args.config:
        prm = inputs.load_config(args.config).controller
    else:
        prm = ControllerParams()
        period = bag_period(run)
        if args.dt is None and period is not None:
            prm = with_bag_period(prm, period, run.path)
    return options.controller_overrides(prm, args)


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker replay``; returns the exit code."""
    if args.reevaluate:
        run = read_run(args.bag, odom=args.odom, reference=args.reference,
                       command=args.command)
        if not (math.isfinite(args.tolerance) and args.tolerance >= 0.0):
            msg = f'--tolerance must be >= 0, got {args.tolerance!r}'
            raise BadInputError(msg)
        print(f'reference: {run.reference_source}')
        rep = reevaluate(run, _params(args, run), args.tolerance)
        rep['reference_source'] = run.reference_source
        print(format_reevaluation(rep))
        if args.json:
            try:
                with open(args.json, 'w', encoding='utf-8') as fh:
                    json.dump(rep, fh, indent=2)
                    fh.write('\n')
            except OSError as exc:
                msg = f'--json: cannot write {args.json!r}: {exc.strerror}'
                raise BadInputError(msg) from None
        return 0
    if 'ROS_DOMAIN_ID' not in os.environ:
        print('note: ROS_DOMAIN_ID is not set; publishing on domain 0')
    republish(args.bag, rate=args.rate, topics=args.topics, loop=args.loop, clock=args.clock,
              wait_for_subscribers=args.wait_for_subscribers)
    return 0
