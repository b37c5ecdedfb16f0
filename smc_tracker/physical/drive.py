"""
The controller driving the physical robot in-process, in lockstep (no DDS).

:func:`drive` chains the loops as the lockstep nodes chain them: the
reference scheduler samples the trajectory (as ``reference_publisher``
sends it), :class:`~smc_tracker.ros.controller_loop.ControllerLoop` answers
each odometry stamp, :class:`~smc_tracker.physical.loop.PhysicalLoop` steps
on the answer. Headings go through the quaternion as the messages carry
them. The result holds per step the odometry, the ground truth, the
reference and the command sent, so a run can be measured (bench) or
identified (``smc-tracker identify`` reads the same quantities from a bag).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.model import yaw_roundtrip
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.interface import NS, sec_to_ns
from smc_tracker.physical.loop import PhysicalLoop, PhysicalOut
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig
from smc_tracker.ros.reference_loop import ReferenceScheduler, SchedulerConfig

__all__ = ['DriveResult', 'drive']


@dataclass(frozen=True)
class DriveResult:
    """One lockstep run: arrays over the N odometry stamps (the last has no command)."""

    t: np.ndarray          # (N,) [s]
    odom: np.ndarray       # (N, 5) encoder odometry x, y, theta, v, w
    truth: np.ndarray      # (N, 5) physics
    ref: np.ndarray        # (N, 3) reference pose at each stamp (nan: none)
    command: np.ndarray    # (N, 2) command answering each stamp (torques or v, w; nan: none)


def drive(robot: PhysicalLoop, params: ControllerParams, trajectory: Any, duration: float,
          cmd_vel: bool = False, resolution: float = 0.05,
          cmd_vel_window: float = 0.0) -> DriveResult:
    """
    Run ``duration`` [s] of lockstep control of ``robot`` on ``trajectory``.

    ``cmd_vel``: the controller publishes velocity commands (the robot must
    be in velocity mode), else wheel torques. ``resolution`` [s]: the
    spacing of the trajectory points the reference publisher sends.
    ``cmd_vel_window`` [s]: the controller's ``cmd_vel_window``.
    """
    dt = params.dt
    flat = {'lockstep': True, 'duration': duration, 'dt': dt, 'start_mode': 'odom',
            'start_time': 0.0, 'trajectory_resolution': resolution}
    sched = ReferenceScheduler(trajectory, SchedulerConfig.from_flat(
        {**_scheduler_defaults(), **flat}))
    sampled, start = sched.trajectory()
    pts, prev = [], None
    for r in sampled.points:   # what trajectory_to_msg + msg_to_trajectory do to a point
        th = float(yaw_roundtrip(r.theta))
        th = th if prev is None else prev + math.remainder(th - prev, 2.0 * math.pi)
        prev = th
        pts.append(r._replace(t=sec_to_ns(r.t) / NS, theta=th))
    ctl = ControllerLoop(params, LoopConfig(dt=dt, lockstep=True, cmd_vel_mode=cmd_vel,
                                            cmd_vel_window=cmd_vel_window))
    ctl.on_trajectory(start, 'odom', SampledTrajectory.from_points(pts))
    n = int(round(duration / dt))
    t: list[float] = []
    odom: list[tuple[float, ...]] = []
    truth: list[tuple[float, ...]] = []
    ref: list[tuple[float, ...]] = []
    cmd: list[tuple[float, ...]] = []
    out: PhysicalOut | None = robot.start(0, 0.0)
    while out is not None:
        t.append(out.stamp / NS)
        odom.append(out.state)
        truth.append(out.truth)
        if len(t) > n:
            ref.append((math.nan,) * 3)
            cmd.append((math.nan,) * 2)
            break
        x = out.state
        ctl.on_odometry(out.stamp, (x[0], x[1], float(yaw_roundtrip(x[2])), x[3], x[4]),
                        'odom', 0.0)
        steps = ctl.lockstep_steps(0.0)
        if len(steps) != 1 or steps[0].cmd is None:
            msg = f'the controller did not answer the odometry of t = {t[-1]} s'
            raise RuntimeError(msg)
        s = steps[0]
        rf = s.ref
        ref.append((rf.x, rf.y, rf.theta) if rf is not None else (math.nan,) * 3)
        assert s.cmd is not None
        c = (s.v, s.w) if cmd_vel else (float(s.cmd.tau_r), float(s.cmd.tau_l))
        cmd.append(c)
        out = robot.on_command(c, s.stamp, 0, 0.0)
    return DriveResult(np.array(t), np.array(odom), np.array(truth), np.array(ref),
                       np.array(cmd))


def _scheduler_defaults() -> dict[str, Any]:
    from smc_tracker.params import defaults
    return defaults('reference_publisher')
