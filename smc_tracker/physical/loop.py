"""
The physical robot's logic without rclpy: commands in, encoder odometry and ground truth out.

:class:`PhysicalLoop` is to ``physical_robot`` what
:class:`~smc_tracker.ros.robot_loop.RobotLoop` is to ``sim_robot``, with the
same protocol: the command in force, the command timeout and the brake, the
refusal of non-finite and absurd commands, the end after ``max_duration``
and lockstep (step only on the command answering the last odometry; resend
an unanswered one). A step of ``dt`` runs the MuJoCo physics
(:class:`~smc_tracker.physical.model.PhysicalModel`) with the motor torques
held between encoder reads; the encoders are read at ``encoder.rate``
(:class:`~smc_tracker.physical.model.EncoderOdometry`), and in velocity mode
the per-wheel PI loop (:class:`~smc_tracker.physical.model.WheelPI`) sets the
torques at each read. A stale command or the brake asks the PI loop for
zero wheel speed (the motors hold the robot). A command takes effect
``motor.delay`` after it arrived (whole physics steps).

Times as in ``RobotLoop``: ``now`` [ns] the node's clock, ``wall`` [s] a
steady clock; with ``sim_clock`` every stamp is k dt.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Any, Mapping, NamedTuple

from smc_tracker.errors import BadConfigError
from smc_tracker.interface import sec_to_ns
from smc_tracker.physical.model import EncoderOdometry, PhysicalModel, PhysicalParams, WheelPI

__all__ = ['PhysicalConfig', 'PhysicalLoop', 'PhysicalOut', 'ABSURD', 'physical_params_from',
           'check_timing', 'physical_loop_from_flat']

ABSURD = 1e6       # [N m] or [m/s, rad/s]: a command beyond this is refused as absurd
_THROTTLE = 1.0    # [s] wall: a repeated warning of one kind is logged once per this


def _steps(what: str, duration: float, unit: float, unit_name: str, zero_ok: bool = False
           ) -> int:
    """Return ``duration / unit`` as a whole number, else BadConfigError naming both."""
    n = int(round(duration / unit))
    if abs(n * unit - duration) > 1e-9 * max(1.0, duration) or (n < 1 and not zero_ok):
        msg = (f'{what} = {duration!r} s must be a whole multiple of {unit_name} = '
               f'{unit!r} s')
        raise BadConfigError(msg)
    return n


@dataclass(frozen=True)
class PhysicalConfig:
    """Fixed settings of the physical robot (read-only parameters of the node)."""

    dt: float = 0.01                     # [s] odometry period (one lockstep step)
    velocity_mode: bool = False          # cmd_vel input (else wheel torques)
    lockstep: bool = False
    sim_clock: bool = False              # stamps are k dt (publish_clock or lockstep)
    command_timeout: float = 0.5         # [s] of stamps; 0 = never (not in lockstep)
    max_duration: float = 0.0            # [s] simulated; 0 = never
    lockstep_resend: float = 1.0         # [s] wall; 0 = never
    encoder_ticks: int = 4096            # ticks per wheel revolution
    encoder_rate: float = 100.0          # [Hz] encoder reads (dead reckoning, PI loop)
    velocity_window: int = 1             # encoder reads averaged into the velocity
    kp: float = 1.0                      # [N m s/rad] velocity PI, each wheel
    ki: float = 10.0                     # [N m/rad]
    motor_delay: float = 0.0             # [s] from a command's arrival to the motors
    settle: float = 0.2                  # [s] of zero torque before t = 0

    @classmethod
    def from_flat(cls, f: Mapping[str, Any]) -> PhysicalConfig:
        """Build the settings from a ``physical_robot`` flat parameter dict."""
        return cls(dt=float(f['dt']), velocity_mode=f['input_mode'] == 'velocity',
                   lockstep=bool(f['lockstep']),
                   sim_clock=bool(f['publish_clock']) or bool(f['lockstep']),
                   command_timeout=float(f['command_timeout']),
                   max_duration=float(f['max_duration']),
                   lockstep_resend=float(f['lockstep_resend']),
                   encoder_ticks=int(f['encoder.ticks_per_rev']),
                   encoder_rate=float(f['encoder.rate']),
                   velocity_window=int(f['encoder.velocity_window']),
                   kp=float(f['velocity.kp']), ki=float(f['velocity.ki']),
                   motor_delay=float(f['motor.delay']), settle=float(f['settle_time']))


def check_timing(params: PhysicalParams, cfg: PhysicalConfig) -> tuple[int, int, int]:
    """
    Return (encoder reads per dt, physics steps per read, physics steps of the motor delay).

    dt must be whole encoder periods, an encoder period whole physics steps
    and the delay whole physics steps: else BadConfigError naming them.
    """
    ts = params.timestep
    enc_period = 1.0 / cfg.encoder_rate
    reads = _steps('dt', cfg.dt, enc_period, '1 / encoder.rate')
    steps = _steps('1 / encoder.rate', enc_period, ts, 'physical.timestep')
    delay = _steps('motor.delay', cfg.motor_delay, ts, 'physical.timestep', zero_ok=True)
    return reads, steps, delay


class PhysicalOut(NamedTuple):
    """An odometry message to publish: encoder odometry and ground truth, and their stamp."""

    stamp: int                           # [ns]
    state: tuple[float, ...]             # encoders: x [m], y [m], theta [rad], v [m/s], w [rad/s]
    truth: tuple[float, ...]             # physics: the same quantities


def physical_params_from(f: Mapping[str, Any]) -> PhysicalParams:
    """Build the PhysicalParams from the ``physical.*`` entries of a flat dict."""
    return PhysicalParams(**{g.name: float(f[f'physical.{g.name}'])
                             for g in fields(PhysicalParams)})


class PhysicalLoop:
    """The physical_robot's decisions; ``log`` collects (level, text) for the node to log."""

    def __init__(self, params: PhysicalParams, cfg: PhysicalConfig,
                 initial: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Build and settle the model at ``initial`` (x, y, theta); no command, not started."""
        self.params = params
        self.cfg = cfg
        self.enc_reads, self.enc_steps, self.delay_steps = check_timing(params, cfg)
        self.model = PhysicalModel(params, initial, cfg.settle)
        self.odom = EncoderOdometry(params.wheel_radius, params.half_axle, cfg.encoder_ticks,
                                    cfg.velocity_window, initial)
        self.odom.reset(*self.model.wheel_angles())
        self.pi = WheelPI(cfg.kp, cfg.ki, params.tau_max)
        self.log: list[tuple[str, str]] = []
        self.k = 0                                       # steps of dt done
        self.cmd: tuple[float, float] | None = None      # torques [N m] or velocities
        self.brake = False
        self.cmd_time_ns: int | None = None
        self.awaiting = False
        self.started = False
        self.stopped_reported = False
        self.finished = False
        self.last_out_wall: float | None = None
        self.last_cmd_wall: float | None = None
        self._warned: dict[str, float] = {}
        # (physics step it takes effect, command or None for a stop) in order
        self._pending: list[tuple[int, tuple[float, float] | None]] = []
        self._active: tuple[float, float] | None = None  # what the motors act on
        self._torques = (0.0, 0.0)                       # [N m] held between encoder reads

    # time -------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Return the simulation time t_k = k dt [s]."""
        return self.k * self.cfg.dt

    def stamp_ns(self, now: int) -> int:
        """Return the stamp [ns] of the current state: k dt with ``sim_clock``, else ``now``."""
        if self.cfg.sim_clock:
            return sec_to_ns(self.sim_time())
        return now

    def _out(self, now: int, wall: float) -> PhysicalOut:
        self.last_out_wall = wall
        return PhysicalOut(self.stamp_ns(now), self.odom.state(), self.model.truth())

    def _throttled(self, kind: str, level: str, text: str, wall: float) -> None:
        last = self._warned.get(kind)
        if last is None or wall - last >= _THROTTLE:
            self._warned[kind] = wall
            self.log.append((level, text))

    # inputs -----------------------------------------------------------------------------
    def on_command(self, cmd: tuple[float, float], stamp: int | None, now: int, wall: float,
                   brake: bool = False) -> PhysicalOut | None:
        """Take a command answering ``stamp`` [ns] (as ``RobotLoop.on_command``)."""
        if not all(math.isfinite(c) for c in cmd):
            self._throttled('nonfinite', 'warning', f'non-finite command ignored: {cmd}', wall)
            return None
        if any(abs(c) > ABSURD for c in cmd):
            self._throttled('absurd', 'warning',
                            f'absurd command ignored (|value| > {ABSURD:g}): {cmd}', wall)
            return None
        if brake and not self.brake and not self.cfg.lockstep:
            self.log.append(('warning', 'brake command: braking to rest'))
        self.brake = brake
        self.last_cmd_wall = wall
        if self.cfg.lockstep:
            if not self.awaiting:
                return None
            if stamp is not None and stamp != self.stamp_ns(now):
                return None
            self.cmd = (float(cmd[0]), float(cmd[1]))
            self.awaiting = False
            return self._advance(now, wall)
        self.cmd = (float(cmd[0]), float(cmd[1]))
        self.cmd_time_ns = self.stamp_ns(now)
        return None

    def stale(self, now: int) -> bool:
        """Say whether the robot brakes: no command, the brake, or (free-running) a timeout."""
        c = self.cfg
        if self.cmd is None or self.brake:
            return True
        if c.lockstep or c.command_timeout <= 0.0 or self.cmd_time_ns is None:
            return False
        return (self.stamp_ns(now) - self.cmd_time_ns) > sec_to_ns(c.command_timeout)

    # stepping ---------------------------------------------------------------------------
    def _wheel_targets(self, cmd: tuple[float, float]) -> tuple[float, float]:
        """Wheel speeds [rad/s] (right, left) of the velocity command (v [m/s], w [rad/s])."""
        p = self.params
        v, w = cmd
        return (v + p.half_axle * w) / p.wheel_radius, (v - p.half_axle * w) / p.wheel_radius

    def _set_torques(self) -> None:
        """Set the motor torques [N m] until the next encoder read from the command in force."""
        act = self._active
        if act is None:   # stopped: hold zero wheel speed
            self._torques = self.pi.update((0.0, 0.0), self.odom.wheel_speed, 1.0 /
                                           self.cfg.encoder_rate)
        elif self.cfg.velocity_mode:
            self._torques = self.pi.update(self._wheel_targets(act), self.odom.wheel_speed,
                                           1.0 / self.cfg.encoder_rate)
        else:
            self._torques = act

    def _physics(self, n: int) -> None:
        """Run ``n`` physics steps, switching to each delayed command at its step."""
        m = self.model
        while n > 0:
            if self._pending and self._pending[0][0] <= m.steps:
                prev = self._active
                self._active = self._pending.pop(0)[1]
                if not self.cfg.velocity_mode and self._active is not None:
                    self._torques = self._active
                elif prev is not None and self._active is None:
                    self.pi.integral = [0.0, 0.0]
                continue
            run = n
            if self._pending:
                run = min(run, self._pending[0][0] - m.steps)
            m.advance(self._torques, run)
            n -= run

    def integrate(self, now: int) -> None:
        """One step over dt: the command (or the stop) reaches the motors after the delay."""
        stopped = self.stale(now)
        if stopped and not self.stopped_reported and self.cmd is not None and not self.brake:
            self.log.append(('warning', 'command timeout: braking to rest'))
        self.stopped_reported = stopped
        new = None if stopped else self.cmd
        last = self._pending[-1][1] if self._pending else self._active
        if new != last or self.k == 0:
            self._pending.append((self.model.steps + self.delay_steps, new))
        enc_period = 1.0 / self.cfg.encoder_rate
        for _ in range(self.enc_reads):
            self._physics(0)          # a command due now takes effect before the read
            self._set_torques()
            self._physics(self.enc_steps)
            self.odom.update(*self.model.wheel_angles(), enc_period)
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

    def start(self, now: int, wall: float) -> PhysicalOut:
        """Start the run (its readers are there): return the first odometry (k = 0)."""
        self.started = True
        self.awaiting = self.cfg.lockstep
        return self._out(now, wall)

    def step(self, now: int, wall: float) -> PhysicalOut | None:
        """Advance by dt free-running (not lockstep); return the odometry (None: at the end)."""
        if self.cfg.lockstep or not self.started:
            return None
        if self.at_end():
            return None
        self.integrate(now)
        return self._out(now, wall)

    def resend(self, now: int, wall: float) -> PhysicalOut | None:
        """Lockstep: the unanswered odometry again once ``lockstep_resend`` passed, else None."""
        r = self.cfg.lockstep_resend
        if not (self.started and self.awaiting and r > 0.0):
            return None
        if self.last_out_wall is not None and wall - self.last_out_wall <= r:
            return None
        self.log.append(('warning', f'lockstep: no command for t={self.sim_time():.3f} s after '
                                    f'{r} s; resending the odometry'))
        return self._out(now, wall)

    def _advance(self, now: int, wall: float) -> PhysicalOut | None:
        """Lockstep: apply the command that answered odom k, return odom k+1."""
        if self.at_end():
            return None
        self.integrate(now)
        truth = self.model.truth()
        if not all(math.isfinite(c) for c in truth + self.odom.state()):
            self.log.append(('error', f'state not finite at t={self.sim_time()} s: {truth}'))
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


def physical_loop_from_flat(f: Mapping[str, Any]) -> PhysicalLoop:
    """Build the loop of a ``physical_robot`` flat parameter dict (model, settings, initial)."""
    return PhysicalLoop(physical_params_from(f), PhysicalConfig.from_flat(f),
                        (f['initial.x'], f['initial.y'], f['initial.theta']))
