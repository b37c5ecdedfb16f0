"""
Command-line options shared by the ``smc-tracker`` subcommands, and their parser.

Each group of options is written once, as a function that adds it to a
parser. :func:`parent` makes an ``argparse`` parent parser of groups, which
``smc-tracker`` (:mod:`smc_tracker.cli.main`) gives to a subcommand through
``parents=``; the subcommand's ``add_arguments(parser, shared=True)`` adds
the same groups itself when called on a parser built without them.

:class:`Parser` takes a value that starts with a minus sign and has commas
(``--initial-pose -1,1,1.0``) as a value, as a user types it; plain
``argparse`` (before Python 3.13) takes it for an unknown option.
"""

from __future__ import annotations

import argparse
import re
from typing import Any, Callable, Sequence

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.errors import BadInputError

__all__ = ['Parser', 'parent', 'GROUPS', 'controller_options', 'topic_options',
           'trajectory_options', 'initial_pose_option', 'add_groups', 'controller_overrides']

# argparse's own negative numbers (-1, -.5), with an exponent (-1e-3), and comma-separated
# lists that start with a minus sign and a digit (-1,1,1.0): never an option of this package
_NEGATIVE_VALUE = re.compile(r'^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-[\d.][\w.+-]*(,[\w.+-]*)+$')


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` that takes ``-1,1,1.0`` after an option as its value."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # what argparse asks before it takes a word that starts with '-' for an option
        self._negative_number_matcher = _NEGATIVE_VALUE


def controller_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--controller``, ``--law``: the control law (over the one of ``--config``)."""
    from smc_tracker.core.controllers import CONTROLLERS, LAWS
    parser.add_argument('--controller', choices=CONTROLLERS, default=None,
                        help="controller (default: the config's, else smc); smc-paper is the "
                             "paper's literal law with its gains and lambda1 = lambda2 = 1 "
                             'unless the config sets lambda (docs/paper.md section 7)')
    parser.add_argument('--law', choices=LAWS, default=None,
                        help='reaching law: sign (18), power (20), proposed (21, default)')


def topic_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--odom``, ``--reference``, ``--command``: the topics read from a bag."""
    parser.add_argument('--odom', default='odom', help='odometry topic (default: odom)')
    parser.add_argument('--reference', default='reference',
                        help='reference topic (default: reference)')
    parser.add_argument('--command', default=None,
                        help='command topic (default: wheel_torques, else cmd_vel)')


def trajectory_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--trajectory``, ``--waypoints``: the reference."""
    from smc_tracker.params import TRAJECTORIES
    parser.add_argument('--trajectory', choices=TRAJECTORIES, default=None,
                        help='reference trajectory (default: the one of --config)')
    parser.add_argument('--waypoints', metavar='FILE.csv', default=None,
                        help='waypoint CSV (header t,x,y[,theta]); implies --trajectory '
                             'waypoints')


def initial_pose_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--initial-pose X,Y,THETA``: where the (simulated) robot starts."""
    parser.add_argument('--initial-pose', metavar='X,Y,THETA', default=None,
                        help='initial robot pose [m, m, rad] (default: the config, else '
                             '0,0,0); a negative X as -1,1,0 or --initial-pose=-1,1,0')


# name -> the function that adds the group
GROUPS: dict[str, Callable[[argparse.ArgumentParser], None]] = {
    'controller': controller_options,
    'topics': topic_options,
    'trajectory': trajectory_options,
    'initial_pose': initial_pose_option,
}


def parent(names: Sequence[str]) -> Parser:
    """Return a parent parser (``add_help=False``) holding the groups ``names``."""
    p = Parser(add_help=False)
    add_groups(p, names)
    return p


def add_groups(parser: argparse.ArgumentParser, names: Sequence[str]) -> None:
    """Add the groups ``names`` to ``parser`` (a parser built without their parent)."""
    for name in names:
        GROUPS[name](parser)


def controller_overrides(prm: ControllerParams, args: argparse.Namespace) -> ControllerParams:
    """Return ``prm`` with ``--controller``, ``--law`` and ``--dt`` of ``args`` (when given)."""
    kw: dict[str, Any] = {}
    if getattr(args, 'controller', None):
        kw['controller'] = args.controller
    if getattr(args, 'law', None):
        kw['law'] = args.law
    if getattr(args, 'dt', None) is not None:
        kw['dt'] = args.dt
    try:
        return prm.with_(**kw) if kw else prm
    except ValueError as exc:  # ControllerParams refuses the --dt
        msg = f'--dt: {exc}'
        raise BadInputError(msg) from None
