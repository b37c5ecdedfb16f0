"""
The ``smc-tracker`` command: one subcommand per module in this package.

A failure the user caused (:class:`~smc_tracker.errors.SmcTrackerError`: bad
input, bad bag, bad config) exits with code 2 and its message; any other
exception is a bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from smc_tracker.cli import options
from smc_tracker.errors import SmcTrackerError

# subcommand -> (module, one-line help)
SUBCOMMANDS = {
    'simulate': ('smc_tracker.cli.simulate', 'one offline closed-loop run; prints metrics'),
    'experiment': ('smc_tracker.cli.experiment', "the paper's section 4 as a report"),
    'run': ('smc_tracker.cli.run', 'the three nodes over DDS, recorded to a bag'),
    'analyze': ('smc_tracker.cli.analyze', 'metrics and figures from recorded bags'),
    'replay': ('smc_tracker.cli.replay', 'republish a bag, or re-evaluate a controller on it'),
    'tune': ('smc_tracker.cli.tune', 'gains for a robot and its trajectories, by simulation'),
    'identify': ('smc_tracker.cli.identify', 'mass, inertia, friction and delay from bags'),
}


def build_parser() -> argparse.ArgumentParser:
    """
    Parser of every subcommand.

    A module's ``SHARED`` names the option groups of
    :mod:`smc_tracker.cli.options` it takes (given through ``parents=``);
    its ``add_arguments`` adds the others.
    """
    parser = options.Parser(prog='smc-tracker', description=__doc__)
    # not 'command': analyze and replay have a --command option (the command topic), whose
    # default would overwrite the subcommand's name in the namespace
    sub = parser.add_subparsers(dest='subcommand', required=True, metavar='command')
    for name, (modname, help_text) in SUBCOMMANDS.items():
        mod = importlib.import_module(modname)
        shared = tuple(getattr(mod, 'SHARED', ()))
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text),
                           parents=[options.parent(shared)] if shared else [])
        if shared:
            mod.add_arguments(p, shared=False)
        else:
            mod.add_arguments(p)
        p.set_defaults(_main=mod.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``smc-tracker``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = list(argv) if argv is not None else sys.argv[1:]  # the command, for records
    try:
        return int(args._main(args) or 0)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except SmcTrackerError as exc:  # the user's input, bag or config: the message, no traceback
        print(f'smc-tracker {args.subcommand}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
