"""
Disturbance model of Assumption 1: f = [f1, f2] added to the dynamics.

Each component is drawn independently and held for ``period`` seconds, so the
disturbance means the same thing whatever the integration step. Three
distributions (``distribution``):

- ``gaussian`` (default): N(0, variance), section 4 of the paper (variance
  0.5). Unbounded: with sigma = sqrt(0.5) = 0.707 > l = 0.6, |f_i| > l on
  about 40 % of the samples, so Assumption 1 (|f_i| <= f_m < l) does not hold.
  ``clip`` > 0 clips it to [-clip, clip] (the clipped mass sits ON the bound:
  with clip 0.5 about 48 % of the samples are exactly +-0.5).
- ``truncated``: N(0, variance) conditioned on |f_i| <= ``bound`` (rejection
  from the same Gaussian stream): the paper's Gaussian restricted to its own
  stated bound f_m = 0.5, so Assumption 1 holds with f_m = bound < l. This is
  the bounded option the reproduction uses (docs/paper.md says why: it keeps
  the paper's distribution inside the bound instead of piling mass on it).
- ``uniform``: U(-bound, bound): bounded, variance bound^2 / 3.

Samples come from ``numpy.random.default_rng(seed)``: the same seed gives the
same sequence in the offline simulation and in the simulated-robot node.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import numbers

import numpy as np

from smc_tracker.core.ranges import DISTURBANCE_RANGES, in_range, range_text
from smc_tracker.errors import BadConfigError

__all__ = ['DisturbanceParams', 'DisturbanceSequence', 'DISTRIBUTIONS']

DISTRIBUTIONS = ('gaussian', 'truncated', 'uniform')


@dataclass(frozen=True)
class DisturbanceParams:
    """Held random disturbance (zero when ``enabled`` is false); see the module text."""

    enabled: bool = True
    variance: float = 0.5     # [(m/s^2)^2] and [(rad/s^2)^2] per component (gaussian, truncated)
    period: float = 0.01      # [s] a new sample every period
    clip: float = 0.0         # [m/s^2, rad/s^2] gaussian only: clip |f_i| to it; 0 = unbounded
    seed: int = 0
    distribution: str = 'gaussian'   # gaussian | truncated | uniform
    bound: float = 0.5        # [m/s^2, rad/s^2] f_m of truncated and uniform: |f_i| <= bound

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            msg = (f'disturbance.distribution must be one of {", ".join(DISTRIBUTIONS)}, '
                   f'got {self.distribution!r}')
            raise BadConfigError(msg)
        for name, rng in DISTURBANCE_RANGES.items():
            val = getattr(self, name)
            kind, what = ((int, 'an integer') if name == 'seed' else
                          (numbers.Real, 'a finite number'))
            if isinstance(val, bool) or not isinstance(val, kind) \
                    or not in_range(float(val), rng):
                msg = f'disturbance.{name} must be {what} in {range_text(rng)}, got {val!r}'
                raise BadConfigError(msg)


class DisturbanceSequence:
    """The held samples of one run, generated on demand from one seeded stream."""

    _CHUNK = 1024

    def __init__(self, params: DisturbanceParams) -> None:
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self._samples = np.zeros((0, 2))
        self._std = math.sqrt(params.variance)
        self._accepted = np.zeros(0)   # truncated: accepted values not yet paired

    def _draw(self, m: int) -> np.ndarray:
        """Return the next ``m`` samples (m, 2) of the stream."""
        p = self.params
        if p.distribution == 'uniform':
            return self._rng.uniform(-p.bound, p.bound, (m, 2))
        if p.distribution == 'truncated':
            if self._std == 0.0:
                return np.zeros((m, 2))
            # rejection from one flat Gaussian stream, in order: the accepted sequence does
            # not depend on how the stream is cut into draws
            while len(self._accepted) < 2 * m:
                x = self._rng.standard_normal(max(2 * m, 2 * self._CHUNK)) * self._std
                self._accepted = np.concatenate([self._accepted, x[np.abs(x) <= p.bound]])
            out, self._accepted = self._accepted[:2 * m], self._accepted[2 * m:]
            return out.reshape(m, 2)
        new = self._rng.standard_normal((m, 2)) * self._std
        if p.clip > 0.0:
            new = np.clip(new, -p.clip, p.clip)
        return new

    def index(self, t: float) -> int:
        """Sample index in force at time ``t`` [s] (t >= 0)."""
        return max(0, int(math.floor(t / self.params.period + 1e-9)))

    def samples(self, n: int) -> np.ndarray:
        """Return the first ``n`` samples, shape (n, 2)."""
        while len(self._samples) < n:
            # the stream of a seeded Generator does not depend on how it is cut into
            # draws, so drawing exactly what a whole run needs gives the same samples
            m = max(self._CHUNK, n - len(self._samples)) if len(self._samples) else n
            self._samples = np.concatenate([self._samples, self._draw(m)])
        return self._samples[:n]

    def at(self, t: float) -> tuple[float, float]:
        """Disturbance [m/s^2, rad/s^2] in force at time ``t`` [s]."""
        if not self.params.enabled:
            return 0.0, 0.0
        j = self.index(t)
        s = self.samples(j + 1)[j]
        return float(s[0]), float(s[1])
