"""
Bounded-disturbance model of Assumption 1: f = [f1, f2] added to the dynamics.

Each component is drawn from N(0, variance) (section 4: variance 0.5) and held
for ``period`` seconds, so the disturbance means the same thing whatever the
integration step. ``clip`` > 0 bounds |f_i| (Assumption 1's f_mi); 0 leaves
the Gaussian unbounded, as the paper's simulation does. Samples come from
``numpy.random.default_rng(seed)``: the same seed gives the same sequence in
the offline simulation and in the simulated-robot node.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = ['DisturbanceParams', 'DisturbanceSequence']


@dataclass(frozen=True)
class DisturbanceParams:
    """Gaussian, held, optionally clipped disturbance (zero when ``enabled`` is false)."""

    enabled: bool = True
    variance: float = 0.5     # [(m/s^2)^2] and [(rad/s^2)^2] per component
    period: float = 0.01      # [s] a new sample every period
    clip: float = 0.0         # [m/s^2, rad/s^2] bound on |f_i|; 0 = unbounded
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.variance) and self.variance >= 0.0):
            msg = f'disturbance.variance must be >= 0, got {self.variance!r}'
            raise ValueError(msg)
        if not (math.isfinite(self.period) and self.period > 0.0):
            msg = f'disturbance.period must be > 0 [s], got {self.period!r}'
            raise ValueError(msg)
        if not (math.isfinite(self.clip) and self.clip >= 0.0):
            msg = f'disturbance.clip must be >= 0 (0 = unbounded), got {self.clip!r}'
            raise ValueError(msg)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            msg = f'disturbance.seed must be an integer >= 0, got {self.seed!r}'
            raise ValueError(msg)


class DisturbanceSequence:
    """The held samples of one run, generated on demand from one seeded stream."""

    _CHUNK = 1024

    def __init__(self, params: DisturbanceParams) -> None:
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self._samples = np.zeros((0, 2))
        self._std = math.sqrt(params.variance)

    def index(self, t: float) -> int:
        """Sample index in force at time ``t`` [s] (t >= 0)."""
        return max(0, int(math.floor(t / self.params.period + 1e-9)))

    def samples(self, n: int) -> np.ndarray:
        """Return the first ``n`` samples, shape (n, 2)."""
        while len(self._samples) < n:
            # the stream of a seeded Generator does not depend on how it is cut into
            # draws, so drawing exactly what a whole run needs gives the same samples
            m = max(self._CHUNK, n - len(self._samples)) if len(self._samples) else n
            new = self._rng.standard_normal((m, 2)) * self._std
            if self.params.clip > 0.0:
                new = np.clip(new, -self.params.clip, self.params.clip)
            self._samples = np.concatenate([self._samples, new])
        return self._samples[:n]

    def at(self, t: float) -> tuple[float, float]:
        """Disturbance [m/s^2, rad/s^2] in force at time ``t`` [s]."""
        if not self.params.enabled:
            return 0.0, 0.0
        j = self.index(t)
        s = self.samples(j + 1)[j]
        return float(s[0]), float(s[1])
