"""Recomputing a run's commands: the controller fed the recorded odometry and reference."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from smc_tracker.analysis.steps import reference_at_odom
from smc_tracker.bag.run_data import RunData
from smc_tracker.core.controllers import (
    advance_memory, Command, control, ControllerParams, initial_memory)
from smc_tracker.core.references import Reference

__all__ = ['recompute_commands']


def recompute_commands(run: RunData, params: ControllerParams | None = None,
                       idx: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """
    Feed the recorded odometry and reference through ``core.controllers.control``.

    One control step per odometry sample that has a reference (the one with
    the same stamp, or the latest before it: the point stream is interpolated at
    the odometry stamps when the bag is read); the aim-point memory advances
    by the stamp difference to the next sample. Returns the
    :class:`~smc_tracker.core.controllers.Command` fields as arrays plus
    ``t`` [s] (odometry stamps) and ``odom_index``.
    """
    prm = params or ControllerParams()
    keep, ri = reference_at_odom(run)
    if idx is not None:
        sel = np.isin(keep, idx)
        keep, ri = keep[sel], ri[sel]
    table = np.empty((len(keep), len(Command._fields)))  # one row per step, not lists
    mem: Any = None
    last_cmd: Command | None = None
    t_prev = math.nan
    for row, (k, r) in enumerate(zip(keep.tolist(), ri.tolist())):
        x, y, th = run.odom_pose[k]
        v, w = run.odom_twist[k]
        ref = Reference(float(run.ref_t[r]), *map(float, run.ref_pose[r]),
                        *map(float, run.ref_vel[r]), *map(float, run.ref_accel[r]))
        tk = float(run.odom_t[k])
        if mem is None:
            mem = initial_memory(ref, prm)
        elif last_cmd is not None:
            mem = advance_memory(mem, last_cmd, tk - t_prev)
        cmd = control((float(x), float(y), float(th), float(v), float(w)), ref, mem, prm)
        table[row] = cmd
        last_cmd, t_prev = cmd, tk
    res = {k: table[:, j] for j, k in enumerate(Command._fields)}
    res['t'] = run.odom_t[keep]
    res['odom_index'] = keep
    return res
