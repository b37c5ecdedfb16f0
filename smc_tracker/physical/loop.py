"""
The physical robot's logic without rclpy: commands in, encoder odometry and ground truth out.

:class:`PhysicalLoop` is to ``physical_robot`` what
:class:`~smc_tracker.ros.robot_loop.RobotLoop` is to ``sim_robot``: the same
command protocol (:class:`~smc_tracker.ros.robot_protocol.RobotProtocol`:
the command in force, the command timeout and the brake, the refusal of
non-finite and absurd commands, the end after ``max_duration`` and lockstep)
with another step. A step of ``dt`` runs the MuJoCo physics
(:class:`~smc_tracker.physical.model.PhysicalModel`) with the motor torques
held between encoder reads; the encoders are read at ``encoder.rate``
(:class:`~smc_tracker.physical.model.EncoderOdometry`), and in velocity mode
the per-wheel PI loop (:class:`~smc_tracker.physical.model.WheelPI`) sets the
torques at each read. A stale command or the brake asks the PI loop for
zero wheel speed (the motors hold the robot). A command takes effect
``motor.delay`` after it arrived (whole physics steps).

Times as in ``RobotProtocol``: ``now`` [ns] the node's clock, ``wall`` [s] a
steady clock; with ``sim_clock`` every stamp is k dt.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Any, Mapping, NamedTuple

from smc_tracker.errors import BadConfigError
from smc_tracker.physical.model import EncoderOdometry, PhysicalModel, PhysicalParams, WheelPI
from smc_tracker.ros.robot_protocol import ABSURD, ProtocolConfig, RobotProtocol

__all__ = ['PhysicalConfig', 'PhysicalLoop', 'PhysicalOut', 'ABSURD', 'physical_params_from',
           'check_timing', 'physical_loop_from_flat']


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
class PhysicalConfig(ProtocolConfig):
    """Fixed settings of the physical robot (read-only parameters of the node)."""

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
        return cls(**ProtocolConfig.protocol_from_flat(f),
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


class PhysicalLoop(RobotProtocol[PhysicalOut]):
    """The physical_robot's decisions; ``log`` collects (level, text) for the node to log."""

    cfg: PhysicalConfig

    def __init__(self, params: PhysicalParams, cfg: PhysicalConfig,
                 initial: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Build and settle the model at ``initial`` (x, y, theta); no command, not started."""
        super().__init__(cfg)
        self.params = params
        self.enc_reads, self.enc_steps, self.delay_steps = check_timing(params, cfg)
        self.model = PhysicalModel(params, initial, cfg.settle)
        self.odom = EncoderOdometry(params.wheel_radius, params.half_axle, cfg.encoder_ticks,
                                    cfg.velocity_window, initial)
        self.odom.reset(*self.model.wheel_angles())
        self.pi = WheelPI(cfg.kp, cfg.ki, params.tau_max)
        # (physics step it takes effect, command or None for a stop) in order
        self._pending: list[tuple[int, tuple[float, float] | None]] = []
        self._active: tuple[float, float] | None = None  # what the motors act on
        self._torques = (0.0, 0.0)                       # [N m] held between encoder reads

    def _record(self, stamp: int) -> PhysicalOut:
        return PhysicalOut(stamp, self.odom.state(), self.model.truth())

    def _not_finite(self) -> tuple[float, ...] | None:
        truth = self.model.truth()
        return None if all(math.isfinite(c) for c in truth + self.odom.state()) else truth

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

    def _dynamics(self, now: int, stopped: bool) -> None:
        """One step over dt: the command (or the stop) reaches the motors after the delay."""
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


def physical_loop_from_flat(f: Mapping[str, Any]) -> PhysicalLoop:
    """Build the loop of a ``physical_robot`` flat parameter dict (model, settings, initial)."""
    return PhysicalLoop(physical_params_from(f), PhysicalConfig.from_flat(f),
                        (f['initial.x'], f['initial.y'], f['initial.theta']))
