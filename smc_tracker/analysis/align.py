"""
A recorded run per control step: robot, reference, errors, s and u aligned (aligned_series).

s and u are the recorded ``controller_state`` rows of the steps when the bag
has them, else recomputed (:mod:`smc_tracker.analysis.recompute`).
"""

from __future__ import annotations

from typing import NotRequired, TypedDict

import numpy as np

from smc_tracker.analysis.recompute import recompute_commands
from smc_tracker.analysis.steps import latest_at_or_before, reference_at_odom
from smc_tracker.bag.run_data import RunData, STAMP_MATCH_TOL
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.model import posture_error
from smc_tracker.core.ops import NUMPY
from smc_tracker.errors import BadBagError
from smc_tracker.interface import STATUS_WAITING

__all__ = ['AlignedSeries', 'aligned_series']


class AlignedSeries(TypedDict):
    """
    A recorded run per control step (:func:`aligned_series`): arrays (K,), and ``source``.

    ``t`` [s] from the run start; robot x, y [m], theta [rad], v [m/s], w
    [rad/s]; reference xr, yr [m], thr [rad], vr [m/s], wr [rad/s], ar
    [m/s^2], alr [rad/s^2]; errors xe, ye [m], the [rad]; s1 [m/s], s2
    [rad/s], u1 [m/s^2], u2 [rad/s^2]; tau_r, tau_l [N m] when known.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    w: np.ndarray
    xr: np.ndarray
    yr: np.ndarray
    thr: np.ndarray
    vr: np.ndarray
    wr: np.ndarray
    ar: np.ndarray
    alr: np.ndarray
    xe: np.ndarray
    ye: np.ndarray
    the: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    source: str
    tau_r: NotRequired[np.ndarray]
    tau_l: NotRequired[np.ndarray]


def aligned_series(run: RunData, params: ControllerParams | None = None) -> AlignedSeries:
    """
    Per control step: time, robot and reference pose, errors (3), s1, s2, u1, u2.

    Errors come from each odometry sample against the reference with the
    same stamp (or the latest before it; a point stream is interpolated at the
    odometry stamps when the bag is read). When the bag holds
    ``controller_state``, the steps are the odometry samples the controller
    acted on (a row whose ``t`` equals the stamp to 1 us; rows of status 1,
    'waiting for inputs', answer none) and s1, s2, u1, u2 are the recorded
    ones; when no row matches a stamp exactly (another
    clock), each odometry sample takes the latest row at or before it.
    Without ``controller_state`` they are recomputed with
    ``core.controllers.control`` and ``params`` (default ControllerParams()),
    at the odometry samples that a recorded command answered (the i-th
    command answers the i-th sample; all samples when there are no commands).
    ``source`` says which.
    """
    keep, ri = reference_at_odom(run)
    if len(keep) == 0:
        msg = (f'bag {run.path!r}: no odometry sample at or after the first reference '
               f'(odometry {run.odom_t[0]:.3f}..{run.odom_t[-1]:.3f} s, reference from '
               f'{run.ref_t[0]:.3f} s)')
        raise BadBagError(msg)
    have = run.has_state and all(f in run.state_fields for f in ('t', 's1', 's2', 'u1', 'u2'))
    if have:
        st = run.state_field('t')
        rows = np.arange(len(st))
        if 'status' in run.state_fields:  # a 'waiting for inputs' row answers no odometry
            rows = rows[run.state_field('status') != STATUS_WAITING]
        order = rows[np.argsort(st[rows], kind='stable')]
        st_sorted = st[order]
        si = latest_at_or_before(st_sorted, run.odom_t[keep], STAMP_MATCH_TOL)
        exact = (si >= 0) & (np.abs(st_sorted[np.maximum(si, 0)] - run.odom_t[keep])
                             <= STAMP_MATCH_TOL)
        sel = exact if exact.any() else si >= 0
        keep, ri, si = keep[sel], ri[sel], order[si[sel]]
        s1, s2 = run.state_field('s1')[si], run.state_field('s2')[si]
        u1, u2 = run.state_field('u1')[si], run.state_field('u2')[si]
        source = 'controller_state' if exact.any() else 'controller_state (latest row)'
    else:
        if 0 < len(run.command) < len(keep):
            # the i-th command answers the i-th control step: steps without one are not steps
            keep, ri = keep[:len(run.command)], ri[:len(run.command)]
        rc = recompute_commands(run, params, keep)
        s1, s2, u1, u2 = rc['s1'], rc['s2'], rc['u1'], rc['u2']
        source = 'recomputed'
    pose, rpose = run.odom_pose[keep], run.ref_pose[ri]
    xe, ye, the = posture_error(NUMPY, pose[:, 0], pose[:, 1], pose[:, 2],
                                rpose[:, 0], rpose[:, 1], rpose[:, 2])
    out: AlignedSeries = {
        't': run.odom_t[keep] - run.t0, 'x': pose[:, 0], 'y': pose[:, 1], 'theta': pose[:, 2],
        'v': run.odom_twist[keep, 0], 'w': run.odom_twist[keep, 1],
        'xr': rpose[:, 0], 'yr': rpose[:, 1], 'thr': rpose[:, 2],
        'vr': run.ref_vel[ri, 0], 'wr': run.ref_vel[ri, 1],
        'ar': run.ref_accel[ri, 0], 'alr': run.ref_accel[ri, 1],
        'xe': np.asarray(xe), 'ye': np.asarray(ye), 'the': np.asarray(the),
        's1': s1, 's2': s2, 'u1': u1, 'u2': u2, 'source': source}
    if have and all(f in run.state_fields for f in ('tau_r', 'tau_l')):
        out['tau_r'], out['tau_l'] = run.state_field('tau_r')[si], run.state_field('tau_l')[si]
    elif not have:
        out['tau_r'], out['tau_l'] = rc['tau_r'], rc['tau_l']
    return out
