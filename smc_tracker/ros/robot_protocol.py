"""
The command protocol of a robot loop, whatever its physics (no rclpy).

:class:`RobotProtocol` is what ``sim_robot``'s
:class:`~smc_tracker.ros.robot_loop.RobotLoop` and ``physical_robot``'s
:class:`~smc_tracker.physical.loop.PhysicalLoop` decide alike: which command
is in force, the command timeout and the brake (the robot is stopped), the
refusal of non-finite and absurd commands, the start, the end after
``max_duration`` and the lockstep protocol (step only on the command
answering the last odometry; resend an unanswered one). A subclass gives one
step of ``dt`` (:meth:`RobotProtocol._dynamics`), the record it hands out
(:meth:`RobotProtocol._record`) and the state that must stay finite.

Times: ``now`` [ns] is the node's clock (the odometry stamp when the robot
does not own the simulation time), ``wall`` [s] a steady clock (command age,
resend, log throttling). With ``sim_clock`` (``publish_clock`` or
``lockstep``) every stamp is k dt, whatever ``now`` says.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Generic, Mapping, Protocol, TypeVar

from smc_tracker.interface import sec_to_ns

__all__ = ['ABSURD', 'ProtocolConfig', 'RobotProtocol', 'StampedState']

ABSURD = 1e6       # [N m] or [m/s, rad/s]: a command beyond this is refused as absurd
_THROTTLE = 1.0    # [s] wall: a repeated warning of one kind is logged once per this


@dataclass(frozen=True)
class ProtocolConfig:
    """The protocol's fixed settings (read-only parameters of a robot node)."""

    dt: float = 0.01                     # [s] one step: the odometry period
    velocity_mode: bool = False          # cmd_vel input (else wheel torques)
    lockstep: bool = False
    sim_clock: bool = False              # stamps are k dt (publish_clock or lockstep)
    command_timeout: float = 0.5         # [s] of stamps; 0 = never (not in lockstep)
    max_duration: float = 0.0            # [s] simulated; 0 = never
    lockstep_resend: float = 1.0         # [s] wall; 0 = never

    @staticmethod
    def protocol_from_flat(f: Mapping[str, Any]) -> dict[str, Any]:
        """Return the protocol's settings of a robot node's flat parameter dict (keywords)."""
        return {'dt': float(f['dt']), 'velocity_mode': f['input_mode'] == 'velocity',
                'lockstep': bool(f['lockstep']),
                'sim_clock': bool(f['publish_clock']) or bool(f['lockstep']),
                'command_timeout': float(f['command_timeout']),
                'max_duration': float(f['max_duration']),
                'lockstep_resend': float(f['lockstep_resend'])}


class StampedState(Protocol):
    """What a loop hands out: a stamp and the (odometry) state it stamps."""

    @property
    def stamp(self) -> int:
        """Return the stamp [ns]."""

    @property
    def state(self) -> tuple[float, ...]:
        """Return the odometry: x [m], y [m], theta [rad], v [m/s], w [rad/s]."""


OutT = TypeVar('OutT', bound=StampedState)


class RobotProtocol(Generic[OutT]):
    """A robot loop's decisions; ``log`` collects (level, text) for the node to log."""

    def __init__(self, cfg: ProtocolConfig) -> None:
        """No command, not started, no step done."""
        self.cfg = cfg
        self.log: list[tuple[str, str]] = []
        self.k = 0                                       # steps done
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

    # what a subclass gives ----------------------------------------------------------------
    def _dynamics(self, now: int, stopped: bool) -> None:
        """Advance the state by dt: the command in force, or stopped (the robot brakes)."""
        raise NotImplementedError

    def _record(self, stamp: int) -> OutT:
        """Return the record of the current state stamped ``stamp`` [ns]."""
        raise NotImplementedError

    def _not_finite(self) -> tuple[float, ...] | None:
        """Return the state to report if any of it is not finite, else None."""
        raise NotImplementedError

    # time -------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Return the simulation time t_k = k dt [s]."""
        return self.k * self.cfg.dt

    def stamp_ns(self, now: int) -> int:
        """Return the stamp [ns] of the current state: k dt with ``sim_clock``, else ``now``."""
        if self.cfg.sim_clock:
            return sec_to_ns(self.sim_time())
        return now

    def _out(self, now: int, wall: float) -> OutT:
        self.last_out_wall = wall
        return self._record(self.stamp_ns(now))

    def _throttled(self, kind: str, level: str, text: str, wall: float) -> None:
        last = self._warned.get(kind)
        if last is None or wall - last >= _THROTTLE:
            self._warned[kind] = wall
            self.log.append((level, text))

    # inputs -----------------------------------------------------------------------------
    def on_command(self, cmd: tuple[float, float], stamp: int | None, now: int, wall: float,
                   brake: bool = False) -> OutT | None:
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

    def integrate(self, now: int) -> None:
        """One step over dt: the command in force, or (stale) the robot brakes to rest."""
        stopped = self.stale(now)
        if stopped and not self.stopped_reported and self.cmd is not None and not self.brake:
            self.log.append(('warning', 'command timeout: braking to rest'))
        self.stopped_reported = stopped
        self._dynamics(now, stopped)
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

    def start(self, now: int, wall: float) -> OutT:
        """Start the run (its readers are there): return the first odometry (k = 0)."""
        self.started = True
        self.awaiting = self.cfg.lockstep
        return self._out(now, wall)

    def step(self, now: int, wall: float) -> OutT | None:
        """Advance by dt free-running (not lockstep); return the odometry (None: at the end)."""
        if self.cfg.lockstep or not self.started:
            return None
        if self.at_end():
            return None
        self.integrate(now)
        return self._out(now, wall)

    def resend(self, now: int, wall: float) -> OutT | None:
        """Lockstep: the unanswered odometry again once ``lockstep_resend`` passed, else None."""
        r = self.cfg.lockstep_resend
        if not (self.started and self.awaiting and r > 0.0):
            return None
        if self.last_out_wall is not None and wall - self.last_out_wall <= r:
            return None
        self.log.append(('warning', f'lockstep: no command for t={self.sim_time():.3f} s after '
                                    f'{r} s; resending the odometry'))
        return self._out(now, wall)

    def _advance(self, now: int, wall: float) -> OutT | None:
        """Lockstep: apply the command that answered odom k, return odom k+1."""
        if self.at_end():
            return None
        self.integrate(now)
        bad = self._not_finite()
        if bad is not None:
            self.log.append(('error', f'state not finite at t={self.sim_time()} s: {bad}'))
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
