"""
The identification excitation: chirps in v_r and w_r that start and end at rest.

:class:`Excite` is the reference that ``smc-tracker identify`` fits the
robot's model on: both velocities sweep a frequency band, uncorrelated, with
analytic accelerations; the pose is integrated with the kinematics (2).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from smc_tracker.core.references import Reference
from smc_tracker.errors import TrajectoryError

__all__ = ['Excite']


@dataclass(frozen=True)
class Excite:
    """
    Identification excitation: linear chirps in v_r and w_r, integrated with (2).

    ``v_r(t) = e(t) (v_mean + v_amp sin phi_v(t))``, ``w_r(t) = e(t) w_amp
    sin phi_w(t)``: phi_v sweeps f_min -> f_max over the duration, phi_w
    f_max -> f_min (the two inputs stay uncorrelated), and e(t) = sin^2 ramps
    up over the first ``ramp`` seconds and down over the last (the reference
    starts and ends at rest). Peak accelerations about v_amp 2 pi f_max
    [m/s^2] and w_amp 2 pi f_max [rad/s^2]: keep them inside the robot's
    limits. The pose is integrated by RK4 on a 5 ms grid (v_r, w_r analytic)
    and within a grid step by one RK4 step from the grid point.
    """

    duration: float = 60.0      # [s]
    v_mean: float = 0.3         # [m/s]
    v_amp: float = 0.5          # [m/s]
    w_amp: float = 1.5          # [rad/s]
    f_min: float = 0.05         # [Hz]
    f_max: float = 0.5          # [Hz]
    ramp: float = 2.0           # [s]
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [m, m, rad]

    def __post_init__(self) -> None:
        for name in ('duration', 'f_min', 'f_max', 'ramp'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                msg = f'excite {name} must be > 0, got {val!r}'
                raise TrajectoryError(msg)
        if 2.0 * self.ramp > self.duration:
            msg = f'excite ramp = {self.ramp!r} s must be at most half the duration'
            raise TrajectoryError(msg)
        h = 0.005
        n = int(math.ceil(self.duration / h))
        grid = [self.start]
        x = self.start
        for k in range(n):
            x = self._rk4(x, k * h, h)
            grid.append(x)
        object.__setattr__(self, '_h', h)
        object.__setattr__(self, '_grid', tuple(grid))

    def _phase(self, t: float, f0: float, f1: float) -> tuple[float, float]:
        """Chirp phase [rad] and its rate [rad/s] at t."""
        k = (f1 - f0) / self.duration
        return 2.0 * math.pi * (f0 * t + 0.5 * k * t * t), 2.0 * math.pi * (f0 + k * t)

    def _envelope(self, t: float) -> tuple[float, float]:
        """e(t) and de/dt [1/s]."""
        rp = self.ramp
        if t < rp:
            a = 0.5 * math.pi / rp
            return math.sin(a * t) ** 2, a * math.sin(2.0 * a * t)
        if t > self.duration - rp:
            u = self.duration - t
            a = 0.5 * math.pi / rp
            return math.sin(a * u) ** 2, -a * math.sin(2.0 * a * u)
        return 1.0, 0.0

    def velocities(self, t: float) -> tuple[float, float, float, float]:
        """Return (v_r [m/s], w_r [rad/s], dv_r/dt [m/s^2], dw_r/dt [rad/s^2]) at t."""
        if t < 0.0 or t > self.duration:
            return 0.0, 0.0, 0.0, 0.0
        e, de = self._envelope(t)
        pv, rv = self._phase(t, self.f_min, self.f_max)
        pw, rw = self._phase(t, self.f_max, self.f_min)
        cv = self.v_mean + self.v_amp * math.sin(pv)
        cw = self.w_amp * math.sin(pw)
        return (e * cv, e * cw, de * cv + e * self.v_amp * math.cos(pv) * rv,
                de * cw + e * self.w_amp * math.cos(pw) * rw)

    def _rk4(self, x: tuple[float, float, float], t: float, h: float
             ) -> tuple[float, float, float]:
        def f(s: tuple[float, float, float], tt: float) -> tuple[float, float, float]:
            v, w, _, _ = self.velocities(tt)
            return v * math.cos(s[2]), v * math.sin(s[2]), w
        k1 = f(x, t)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1)), t + 0.5 * h)  # type: ignore
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2)), t + 0.5 * h)  # type: ignore
        k4 = f(tuple(a + h * b for a, b in zip(x, k3)), t + h)  # type: ignore
        return tuple(a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e)   # type: ignore
                     for a, b, c, d, e in zip(x, k1, k2, k3, k4))

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s]; at rest at its final pose after the duration."""
        grid: tuple[tuple[float, float, float], ...] = getattr(self, '_grid')
        h: float = getattr(self, '_h')
        tc = min(max(t, 0.0), self.duration)
        k = min(int(tc // h), len(grid) - 1)
        x = grid[k]
        if tc - k * h > 0.0:
            x = self._rk4(x, k * h, tc - k * h)
        v, w, a, al = self.velocities(t)
        return Reference(t, x[0], x[1], x[2], v, w, a, al)
