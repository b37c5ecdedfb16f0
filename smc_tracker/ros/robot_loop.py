"""
The simulated robot's logic without rclpy: commands in, odometry out (unit-testable).

:class:`RobotLoop` holds everything the ``sim_robot`` node decides: the
command protocol of :class:`~smc_tracker.ros.robot_protocol.RobotProtocol`
(the command in force, the command timeout and the brake, the refusal of
non-finite and absurd commands, the end after ``max_duration``, lockstep)
with the simulated robot's step: stale or braked, it brakes to rest within
the acceleration limits ``velocity.*``, with no disturbance (its brakes
hold it); velocity mode tracks the command with those limits; the seeded
disturbance (:class:`~smc_tracker.core.disturbance.DisturbanceSequence`,
held at t_k = k dt) is subtracted as in (8); the step is the RK4 of
:func:`smc_tracker.core.model.step`. The node (``ros/robot_node.py``) only
converts messages and publishes the :class:`OdomOut` records this class
returns.

Times as in ``RobotProtocol``: ``now`` [ns] the node's clock, ``wall`` [s]
a steady clock; with ``sim_clock`` every stamp is k dt.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, NamedTuple

from smc_tracker.core.controllers import LimitParams
from smc_tracker.core.disturbance import DisturbanceParams, DisturbanceSequence
from smc_tracker.core.model import accel_from_torque, RobotParams, step
from smc_tracker.params import disturbance_params_from, robot_params_from
from smc_tracker.ros.robot_protocol import ABSURD, ProtocolConfig, RobotProtocol

__all__ = ['RobotLoop', 'RobotConfig', 'OdomOut', 'ABSURD', 'robot_loop_from_flat']


def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


@dataclass(frozen=True)
class RobotConfig(ProtocolConfig):
    """Fixed settings of the simulated robot (read-only parameters of the node)."""

    time_constant: float = 0.0           # [s] velocity tracker (at least dt)
    vdot_max: float = float(LimitParams().vdot_max)   # [m/s^2] tracker and stop
    wdot_max: float = float(LimitParams().wdot_max)   # [rad/s^2]

    @classmethod
    def from_flat(cls, f: Mapping[str, Any]) -> RobotConfig:
        """Build the settings from a ``sim_robot`` flat parameter dict."""
        return cls(**ProtocolConfig.protocol_from_flat(f),
                   time_constant=float(f['velocity.time_constant']),
                   vdot_max=float(f['velocity.vdot_max']),
                   wdot_max=float(f['velocity.wdot_max']))


class OdomOut(NamedTuple):
    """An odometry message to publish: the state after k steps and its stamp."""

    stamp: int                           # [ns]
    state: tuple[float, ...]             # x [m], y [m], theta [rad], v [m/s], w [rad/s]


class RobotLoop(RobotProtocol[OdomOut]):
    """The sim_robot's decisions; ``log`` collects (level, text) for the node to log."""

    cfg: RobotConfig

    def __init__(self, robot: RobotParams, disturbance: DisturbanceParams, cfg: RobotConfig,
                 initial: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)) -> None:
        """Start at rest in ``initial`` (x, y, theta, v, w), no command, not started."""
        super().__init__(cfg)
        self.robot = robot
        self.dist = DisturbanceSequence(disturbance)
        self.x: tuple[float, ...] = tuple(float(c) for c in initial)

    def _record(self, stamp: int) -> OdomOut:
        return OdomOut(stamp, self.x)

    def _not_finite(self) -> tuple[float, ...] | None:
        return None if all(math.isfinite(c) for c in self.x) else self.x

    # stepping ---------------------------------------------------------------------------
    def accel(self, now: int) -> tuple[float, float, bool]:
        """Accelerations [m/s^2, rad/s^2] the input asks for, and whether the robot is stopped."""
        return self._accel(self.stale(now))

    def _accel(self, stale: bool) -> tuple[float, float, bool]:
        c = self.cfg
        v, w = self.x[3], self.x[4]
        if stale or c.velocity_mode:
            vc, wc = (0.0, 0.0) if stale or self.cmd is None else self.cmd
            tc = max(c.time_constant, c.dt)
            vdot = _clip((vc - v) / tc, c.vdot_max)
            wdot = _clip((wc - w) / tc, c.wdot_max)
            return vdot, wdot, stale
        assert self.cmd is not None
        vdot, wdot = accel_from_torque(self.cmd[0], self.cmd[1], self.robot)
        return vdot, wdot, False

    def _dynamics(self, now: int, stopped: bool) -> None:
        """One step over dt: the input's accelerations less the disturbance held at k dt."""
        vdot, wdot, _ = self._accel(stopped)
        f1, f2 = (0.0, 0.0) if stopped else self.dist.at(self.sim_time())
        self.x = step(self.x, (vdot - f1, wdot - f2), self.cfg.dt)


def robot_loop_from_flat(f: Mapping[str, Any]) -> RobotLoop:
    """Build the loop of a ``sim_robot`` flat parameter dict (robot, disturbance, initial)."""
    return RobotLoop(robot_params_from(f), disturbance_params_from(f), RobotConfig.from_flat(f),
                     (f['initial.x'], f['initial.y'], f['initial.theta'], f['initial.v'],
                      f['initial.w']))
