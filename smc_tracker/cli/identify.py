"""
``smc-tracker identify BAG... --out robot.yaml``: the robot's dynamics from recorded runs.

From the commands (``wheel_torques``) and the odometry of torque-mode runs,
least squares on the regressors of the reduced model (7) with joint friction
(docs/design.md, "Identifying the physical robot")::

    int tau_j dt = (r/2) m dv +- (r/(2b)) I dw + c int phi_j dt + f_c int sgn(phi_j) dt

over windows of the run (j = right, left; phi_j = (v +- b w) / r the wheel
speeds from the odometry; dv, dw the change of v and w over the window),
with the torques shifted by the command-to-motion delay, found by a search
over the delay (the one of least residual). Gives the effective mass m and
yaw inertia I (wheel and rotor inertia included), the viscous c and Coulomb
f_c friction of each wheel, the delay, 95 % confidence intervals, and writes
a ``--params-file`` for ``smc_controller`` (``robot.mass``,
``robot.inertia``, ``robot.friction_viscous``, ``robot.friction_coulomb``
(compensated in the torque), the geometry used; the delay in its comments).
``--figure PATH``: the residuals per window. Record an excitation with
``--trajectory excite`` (chirps in v and w). A bag without the odometry or
the torque commands, or whose motion does not excite a parameter, is
refused (exit 2) with what is missing.
"""

from __future__ import annotations

import argparse
import math

from smc_tracker.analysis.identify import (estimate, PARAMETERS, read_series, residual_figure,
                                           UNITS, write_params_file)
from smc_tracker.errors import BadInputError
from smc_tracker.params import inputs

__all__ = ['add_arguments', 'main']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``smc-tracker identify``."""
    parser.add_argument('bags', metavar='BAG', nargs='+', help='recorded torque-mode runs')
    parser.add_argument('--out', metavar='robot.yaml', required=True,
                        help='the smc_controller params file to write')
    parser.add_argument('--config', metavar='FILE.yaml', default=None,
                        help='the wheel radius and half axle of its smc_controller (default: '
                             'the package config)')
    parser.add_argument('--figure', metavar='PATH', default=None, help='residual figure')
    parser.add_argument('--window', metavar='S', type=float, default=0.2,
                        help='integration window [s] (default 0.2)')
    parser.add_argument('--odom', default='odom', help='odometry topic (default odom)')
    parser.add_argument('--command', default='wheel_torques',
                        help='torque command topic (default wheel_torques)')


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker identify``; returns the exit code."""
    from smc_tracker.launcher.params import find_config
    if not (math.isfinite(args.window) and args.window > 0.0):
        msg = f'--window must be a number > 0 [s], got {args.window!r}'
        raise BadInputError(msg)
    cfg = inputs.load_config(str(args.config) if args.config else str(find_config()))
    robot = cfg.controller.robot
    runs = [read_series(b, args.odom, args.command) for b in args.bags]
    est = estimate(runs, robot.wheel_radius, robot.half_axle, window=args.window)
    write_params_file(args.out, est, robot.wheel_radius, robot.half_axle, list(args.bags))
    for n in (*PARAMETERS, 'delay'):
        print(f'{n:8s} = {est.values[n]:.6g} +- {est.ci95[n]:.2g} {UNITS[n]} (95 %)')
    print(f'{est.windows} windows; params file: {args.out}')
    if args.figure:
        residual_figure(est, args.figure)
        print(f'figure: {args.figure}')
    return 0
