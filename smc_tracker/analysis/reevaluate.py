"""
Re-evaluating a controller on a recorded run: its recomputed commands against the recorded ones.

The recorded odometry and reference go through ``core.controllers.control``
offline (:func:`~smc_tracker.analysis.recompute.recompute_commands`); the
result is compared with what the bag recorded (``controller_state`` when
present: torques, u, s; else the command topic's torques), per signal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from smc_tracker.analysis.recompute import recompute_commands
from smc_tracker.bag.run_data import RunData, STAMP_MATCH_TOL
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.errors import BadBagError
from smc_tracker.interface import ARRAY_TYPE

__all__ = ['reevaluate', 'format_reevaluation']


def reevaluate(run: RunData, params: ControllerParams,
               tolerance: float = 1e-6) -> dict[str, Any]:
    """
    Compare recorded commands with those ``params`` computes from the recorded inputs.

    Returns ``{'compared_with': topic, 'steps': n, 'signals': {name: {max_abs,
    rms, first_over_tolerance_s, n_over_tolerance}}}``; times are seconds from
    the run start.
    """
    rc = recompute_commands(run, params)
    t = rc['t']
    out: dict[str, Any] = {'controller': params.controller, 'law': params.law,
                           'dt': params.dt, 'tolerance': tolerance, 'signals': {}}
    pairs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    if run.has_state and 't' in run.state_fields:
        st = run.state_field('t')
        order = np.argsort(st, kind='stable')
        j = np.searchsorted(st[order], t - STAMP_MATCH_TOL, side='left')
        j = np.minimum(j, len(st) - 1)
        ok = np.abs(st[order][j] - t) <= STAMP_MATCH_TOL
        rows = order[j[ok]]
        for name in ('tau_r', 'tau_l', 'vdot', 'wdot', 'u1', 'u2', 's1', 's2'):
            if name in run.state_fields:
                pairs[name] = (t[ok], run.state_field(name)[rows], rc[name][ok])
        out['compared_with'] = run.state_topic
    elif run.command_topic and run.command_type == ARRAY_TYPE and len(run.command):
        # commands carry no stamp: the i-th command answers the i-th control step
        n = min(len(run.command), len(t))
        pairs['tau_r'] = (t[:n], run.command[:n, 0], rc['tau_r'][:n])
        pairs['tau_l'] = (t[:n], run.command[:n, 1], rc['tau_l'][:n])
        out['compared_with'] = run.command_topic
    else:
        msg = (f'bag {run.path!r} has neither controller_state nor torque commands to compare '
               f'with (topics: {", ".join(sorted(run.topics))})')
        raise BadBagError(msg)
    steps = 0
    for name, (tt, rec, new) in pairs.items():
        d = np.abs(new - rec)
        d = np.where(np.isfinite(d), d, np.inf)
        over = np.flatnonzero(d > tolerance)
        steps = len(d)
        out['signals'][name] = {
            'max_abs': float(np.max(d)) if len(d) else 0.0,
            'rms': float(np.sqrt(np.mean(d * d))) if len(d) else 0.0,
            'first_over_tolerance_s': float(tt[over[0]] - run.t0) if len(over) else None,
            'n_over_tolerance': int(len(over)),
        }
    out['steps'] = steps
    return out


def format_reevaluation(rep: dict[str, Any]) -> str:
    """Text table of :func:`reevaluate`."""
    lines = [f're-evaluated controller={rep["controller"]} law={rep["law"]} dt={rep["dt"]:g} s '
             f'against {rep["compared_with"]} ({rep["steps"]} steps, tolerance '
             f'{rep["tolerance"]:g})',
             f'{"signal":<8} {"max |diff|":>12} {"rms diff":>12} {"first over tol [s]":>19} '
             f'{"steps over":>10}']
    for name, s in rep['signals'].items():
        first = 'never' if s['first_over_tolerance_s'] is None \
            else f'{s["first_over_tolerance_s"]:.4f}'
        lines.append(f'{name:<8} {s["max_abs"]:>12.4g} {s["rms"]:>12.4g} {first:>19} '
                     f'{s["n_over_tolerance"]:>10d}')
    return '\n'.join(lines)
