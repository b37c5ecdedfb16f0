"""
One recorded run's numbers as arrays (:class:`RunData`), and its first seconds (:func:`trim_run`).

Times are seconds: odometry and reference samples carry their
``header.stamp``; ``controller_state`` rows their ``t`` field (the stamp of
the odometry the step used); commands without a header the bag's receive
time. :func:`smc_tracker.bag.read.read_run` fills a RunData from a bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any

import numpy as np

from smc_tracker.errors import BadBagError, BadInputError

__all__ = ['RunData', 'STAMP_MATCH_TOL', 'trim_run']

STAMP_MATCH_TOL = 1e-6  # [s] a controller_state row belongs to the odometry of this stamp


@dataclass
class RunData:
    """
    The numbers of one recorded run, as arrays (times in seconds).

    ``odom_t`` (N,) header stamps; ``odom_pose`` (N, 3) x [m], y [m], yaw [rad];
    ``odom_twist`` (N, 2) v [m/s], w [rad/s]. ``ref_t`` (M,) reference times;
    ``ref_pose`` (M, 3); ``ref_vel`` (M, 2) v_r, w_r; ``ref_accel`` (M, 2)
    dv_r/dt, dw_r/dt; ``ref_time_from_start`` (M,). ``state`` (K, F) rows of
    ``controller_state`` with column names ``state_fields``; ``command_t`` (C,)
    and ``command`` (C, 2): [tau_R, tau_L] [N m] (Float64MultiArray) or
    [v, w] [m/s, rad/s] (Twist). ``t0`` is the run start (the first
    reference stamp minus its time_from_start, else the first odometry stamp).
    """

    path: str
    storage: str
    topics: dict[str, str]                      # every topic of the bag -> type
    counts: dict[str, int]                      # messages read per topic
    odom_topic: str
    reference_topic: str
    state_topic: str | None = None
    command_topic: str | None = None
    command_type: str | None = None
    odom_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    odom_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    odom_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ref_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ref_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ref_vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ref_accel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ref_time_from_start: np.ndarray = field(default_factory=lambda: np.zeros(0))
    state_fields: tuple[str, ...] = ()
    state: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    command_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    command: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    command_stamped: bool = False   # command_t are odometry stamps, not receive times
    t0: float = 0.0
    reference_source: str = ''      # what the reference rows are (see bag.read)

    def state_field(self, name: str) -> np.ndarray:
        """Column ``name`` of the controller_state rows."""
        if name not in self.state_fields:
            msg = (f'controller_state field {name!r} not in the bag '
                   f'(fields: {", ".join(self.state_fields) or "none"})')
            raise BadBagError(msg)
        return self.state[:, self.state_fields.index(name)]

    @property
    def has_state(self) -> bool:
        """Say whether the bag holds controller_state rows."""
        return self.state_topic is not None and len(self.state) > 0


def trim_run(run: RunData, duration: float) -> RunData:
    """
    Keep the control steps of the first ``duration`` [s] of a run: stamps in [t0, t0 + duration).

    The half-open interval is that of an offline run of ``duration``
    (``core.simulate``: steps t_k = k dt, k < duration / dt; the state at
    t = duration has no control step). Odometry and reference by stamp,
    controller_state rows by their ``t`` field, commands by their stamp
    when they carry one (else, on a clock of their own, all are kept).
    """
    if not (math.isfinite(duration) and duration > 0.0):
        msg = f'duration must be a finite number > 0 [s], got {duration!r}'
        raise BadInputError(msg)
    end = run.t0 + duration - STAMP_MATCH_TOL
    o, r = run.odom_t < end, run.ref_t < end
    c = run.command_t < end if run.command_stamped else np.ones(len(run.command_t), bool)
    kw: dict[str, Any] = {
        'odom_t': run.odom_t[o], 'odom_pose': run.odom_pose[o], 'odom_twist': run.odom_twist[o],
        'ref_t': run.ref_t[r], 'ref_pose': run.ref_pose[r], 'ref_vel': run.ref_vel[r],
        'ref_accel': run.ref_accel[r], 'ref_time_from_start': run.ref_time_from_start[r],
        'command_t': run.command_t[c], 'command': run.command[c]}
    if run.has_state and 't' in run.state_fields:
        kw['state'] = run.state[run.state_field('t') < end]
    return replace(run, **kw)
