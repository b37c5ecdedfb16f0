"""
The simulated robot's logic without rclpy: commands in, odometry out (unit-testable).

:class:`RobotLoop` holds everything the ``sim_robot`` node decides: which
command is in force, the command timeout and the brake (both brake the robot
to rest within the acceleration limits ``velocity.*``, with no disturbance:
its brakes hold it), the refusal of non-finite and absurd commands, the
velocity tracker of velocity mode, the seeded disturbance
(:class:`~smc_tracker.core.disturbance.DisturbanceSequence`, held at
t_k = k dt and subtracted as in (8)), the RK4 step of
:func:`smc_tracker.core.model.step`, the end after ``max_duration`` and the
lockstep protocol (step only on the command answering the last odometry;
resend an unanswered one). The node (``ros/robot_node.py``) only converts
messages and publishes the :class:`OdomOut` records this class returns.

Times: ``now`` [ns] is the node's clock (the odometry stamp when the robot
does not own the simulation time), ``wall`` [s] a steady clock (command age,
resend, log throttling). With ``sim_clock`` (``publish_clock`` or
``lockstep``) every stamp is k dt, whatever ``now`` says.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, NamedTuple

from smc_tracker.core.controllers import LimitParams
from smc_tracker.core.disturbance import DisturbanceParams, DisturbanceSequence
from smc_tracker.core.model import accel_from_torque, RobotParams, step
from smc_tracker.interface import sec_to_ns
from smc_tracker.params import disturbance_params_from, robot_params_from

__all__ = ['RobotLoop', 'RobotConfig', 'OdomOut', 'ABSURD', 'robot_loop_from_flat']

ABSURD = 1e6       # [N m] or [m/s, rad/s]: a command beyond this is refused as absurd
_THROTTLE = 1.0    # [s] wall: a repeated warning of one kind is logged once per this


def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


@dataclass(frozen=True)
class RobotConfig:
    """Fixed settings of the simulated robot (read-only parameters of the node)."""

    dt: float = 0.01                     # [s] integration step and odometry period
    velocity_mode: bool = False          # cmd_vel input (else wheel torques)
    lockstep: bool = False
    sim_clock: bool = False              # stamps are k dt (publish_clock or lockstep)
    command_timeout: float = 0.5         # [s] of stamps; 0 = never (not in lockstep)
    time_constant: float = 0.0           # [s] velocity tracker (at least dt)
    vdot_max: float = float(LimitParams().vdot_max)   # [m/s^2] tracker and stop
    wdot_max: float = float(LimitParams().wdot_max)   # [rad/s^2]
    max_duration: float = 0.0            # [s] simulated; 0 = never
    lockstep_resend: float = 1.0         # [s] wall; 0 = never

    @classmethod
    def from_flat(cls, f: Mapping[str, Any]) -> RobotConfig:
        """Build the settings from a ``sim_robot`` flat parameter dict."""
        return cls(dt=float(f['dt']), velocity_mode=f['input_mode'] == 'velocity',
                   lockstep=bool(f['lockstep']),
                   sim_clock=bool(f['publish_clock']) or bool(f['lockstep']),
                   command_timeout=float(f['command_timeout']),
                   time_constant=float(f['velocity.time_constant']),
                   vdot_max=float(f['velocity.vdot_max']),
                   wdot_max=float(f['velocity.wdot_max']),
                   max_duration=float(f['max_duration']),
                   lockstep_resend=float(f['lockstep_resend']))


class OdomOut(NamedTuple):
    """An odometry message to publish: the state after k steps and its stamp."""

    stamp: int                           # [ns]
    state: tuple[float, ...]             # x [m], y [m], theta [rad], v [m/s], w [rad/s]


class RobotLoop:
    """The sim_robot's decisions; ``log`` collects (level, text) for the node to log."""

    def __init__(self, robot: RobotParams, disturbance: DisturbanceParams, cfg: RobotConfig,
                 initial: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)) -> None:
        """Start at rest in ``initial`` (x, y, theta, v, w), no command, not started."""
        self.robot = robot
        self.cfg = cfg
        self.dist = DisturbanceSequence(disturbance)
        self.log: list[tuple[str, str]] = []
        self.k = 0                                       # steps done
        self.x: tuple[float, ...] = tuple(float(c) for c in initial)
        self.cmd: tuple[float, float] | None = None      # torques [N m] or velocities
        self.brake = False                               # the last command asked for the brakes
        self.cmd_time_ns: int | None = None              # stamp of the command in force
        self.awaiting = False                            # lockstep: odom k out, no answer yet
        self.started = False
        self.stopped_reported = False                    # braking (timeout or brake)
        self.finished = False
        self.last_out_wall: float | None = None          # [s] last odometry handed out
        self.last_cmd_wall: float | None = None          # [s] last command taken
        self._warned: dict[str, float] = {}              # throttled warnings: kind -> wall

    # time -------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Return the simulation time t_k = k dt [s] (also the disturbance's time)."""
        return self.k * self.cfg.dt

    def stamp_ns(self, now: int) -> int:
        """Return the stamp [ns] of the current state: k dt with ``sim_clock``, else ``now``."""
        if self.cfg.sim_clock:
            return sec_to_ns(self.sim_time())
        return now

    def _out(self, now: int, wall: float) -> OdomOut:
        self.last_out_wall = wall
        return OdomOut(self.stamp_ns(now), self.x)

    def _throttled(self, kind: str, level: str, text: str, wall: float) -> None:
        last = self._warned.get(kind)
        if last is None or wall - last >= _THROTTLE:
            self._warned[kind] = wall
            self.log.append((level, text))

    # inputs -----------------------------------------------------------------------------
    def on_command(self, cmd: tuple[float, float], stamp: int | None, now: int, wall: float,
                   brake: bool = False) -> OdomOut | None:
        """
        Take a command (torques [N m] or velocities [m/s, rad/s]) answering ``stamp`` [ns].

        A non-finite or absurd (beyond :data:`ABSURD`) command is ignored. In
        lockstep the answer to the last odometry (the first command after it
        whose stamp, if any, is that odometry's) steps the robot: the new
        odometry is returned. Otherwise the command is in force from ``now``
        and None is returned.
        """
        if not all(math.isfinite(c) for c in cmd):
            self._throttled('nonfinite', 'warning', f'non-finite command ignored: {cmd}', wall)
            return None
        if any(abs(c) > ABSURD for c in cmd):
            # no drive delivers this; integrating it would overflow the state
            self._throttled('absurd', 'warning',
                            f'absurd command ignored (|value| > {ABSURD:g}): {cmd}', wall)
            return None
        if brake and not self.brake and not self.cfg.lockstep:
            self.log.append(('warning', 'brake command: braking to rest'))
        self.brake = brake
        self.last_cmd_wall = wall
        if self.cfg.lockstep:
            if not self.awaiting:
                return None  # not an answer to an odometry message
            if stamp is not None and stamp != self.stamp_ns(now):
                return None  # answers an earlier odometry (a resent one)
            self.cmd = (float(cmd[0]), float(cmd[1]))
            self.awaiting = False
            return self._advance(now, wall)
        self.cmd = (float(cmd[0]), float(cmd[1]))
        self.cmd_time_ns = self.stamp_ns(now)
        return None

    # stepping ---------------------------------------------------------------------------
    def stale(self, now: int) -> bool:
        """Say whether the robot brakes: no command, the brake, or (free-running) a timeout."""
        c = self.cfg
        if self.cmd is None or self.brake:
            return True
        if c.lockstep or c.command_timeout <= 0.0 or self.cmd_time_ns is None:
            return False
        return (self.stamp_ns(now) - self.cmd_time_ns) > sec_to_ns(c.command_timeout)

    def accel(self, now: int) -> tuple[float, float, bool]:
        """Accelerations [m/s^2, rad/s^2] the input asks for, and whether the robot is stopped."""
        c = self.cfg
        stale = self.stale(now)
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

    def integrate(self, now: int) -> None:
        """One step over dt: the input's accelerations less the disturbance held at k dt."""
        vdot, wdot, stopped = self.accel(now)
        if stopped and not self.stopped_reported and self.cmd is not None and not self.brake:
            self.log.append(('warning', 'command timeout: braking to rest'))
        self.stopped_reported = stopped
        f1, f2 = (0.0, 0.0) if stopped else self.dist.at(self.sim_time())
        self.x = step(self.x, (vdot - f1, wdot - f2), self.cfg.dt)
        self.k += 1

    def at_end(self) -> bool:
        """Say whether ``max_duration`` is reached (logged once)."""
        md = self.cfg.max_duration
        if md > 0.0 and self.k >= int(round(md / self.cfg.dt)):
            if not self.finished:
                self.finished = True
                self.log.append(('info', f'max_duration {md} s reached after {self.k} steps'))
            return True
        return False

    def start(self, now: int, wall: float) -> OdomOut:
        """Start the run (its readers are there): return the first odometry (k = 0)."""
        self.started = True
        self.awaiting = self.cfg.lockstep
        return self._out(now, wall)

    def step(self, now: int, wall: float) -> OdomOut | None:
        """Advance by dt free-running (not lockstep); return the odometry (None: at the end)."""
        if self.cfg.lockstep or not self.started:
            return None
        if self.at_end():
            return None
        self.integrate(now)
        return self._out(now, wall)

    def resend(self, now: int, wall: float) -> OdomOut | None:
        """Lockstep: the unanswered odometry again once ``lockstep_resend`` passed, else None."""
        r = self.cfg.lockstep_resend
        if not (self.started and self.awaiting and r > 0.0):
            return None
        if self.last_out_wall is not None and wall - self.last_out_wall <= r:
            return None
        self.log.append(('warning', f'lockstep: no command for t={self.sim_time():.3f} s after '
                                    f'{r} s; resending the odometry'))
        return self._out(now, wall)

    def _advance(self, now: int, wall: float) -> OdomOut | None:
        """Lockstep: apply the command that answered odom k, return odom k+1."""
        if self.at_end():
            return None
        self.integrate(now)
        if not all(math.isfinite(c) for c in self.x):
            self.log.append(('error', f'state not finite at t={self.sim_time()} s: {self.x}'))
            self.finished = True
            return None
        out = self._out(now, wall)
        self.awaiting = not self.at_end()
        return out

    def state_text(self) -> str:
        """Return the simulation's state in a word or three (diagnostics)."""
        if self.finished:
            return 'finished'
        if not self.started:
            return 'waiting for subscribers'
        if self.cmd is None:
            return 'waiting for commands'
        if self.brake or self.stopped_reported:
            return 'braking'
        return 'running'


def robot_loop_from_flat(f: Mapping[str, Any]) -> RobotLoop:
    """Build the loop of a ``sim_robot`` flat parameter dict (robot, disturbance, initial)."""
    return RobotLoop(robot_params_from(f), disturbance_params_from(f), RobotConfig.from_flat(f),
                     (f['initial.x'], f['initial.y'], f['initial.theta'], f['initial.v'],
                      f['initial.w']))
