"""
The search space of a tune: which gains, over which box, on which scale.

Every tuned gain gets a box ``[lo, hi]`` that must lie inside the range of the
parameter schema (``smc_tracker.core.ranges.PARAM_RANGES``, the ranges
the nodes enforce; an open end of the schema range must not be reached). The
optimiser works on the unit cube: a gain whose box has ``lo > 0`` is mapped on
a log scale (gains span decades), one whose box starts at 0 linearly.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.ranges import PARAM_RANGES
from smc_tracker.errors import BadInputError

__all__ = ['ParamBox', 'ParamSpace', 'DEFAULT_BOXES', 'DEFAULT_TUNED', 'TUNABLE',
           'parse_range', 'build_space']

# gains that shape the control law (dt, limits and the robot are the user's, not tuned)
TUNABLE = ('k1', 'k2', 'l1', 'l2', 'alpha', 'beta', 'gamma', 'p', 'alpha_power',
           'lambda1', 'lambda2', 'lookahead_time', 'lookahead_filter', 'arrival_radius',
           'det_min', 'kx', 'ky', 'kth', 'kv', 'kw')

# default search boxes: wide around the package defaults, inside the schema ranges
DEFAULT_BOXES: dict[str, tuple[float, float]] = {
    'k1': (0.3, 60.0), 'k2': (0.3, 60.0),              # [1/s^2]
    'l1': (0.0, 5.0), 'l2': (0.0, 5.0),                # [m/s^2], [rad/s^2]
    'alpha': (0.05, 2.0), 'beta': (0.03, 10.0), 'gamma': (0.05, 2.0),
    'p': (0.02, 0.98), 'alpha_power': (0.1, 3.0),
    'lambda1': (0.3, 20.0), 'lambda2': (0.3, 20.0),    # [1/s]
    'lookahead_time': (0.0, 1.0),                      # [s]
    'lookahead_filter': (0.02, 2.0),                   # [s]
    'arrival_radius': (0.0, 0.2),                      # [m]
    'det_min': (0.0, 0.5),
    'kx': (0.3, 30.0),                                 # [1/s]
    'ky': (0.3, 100.0),                                # [1/m^2]
    'kth': (0.3, 50.0),                                # [1/m]
    'kv': (1.0, 100.0), 'kw': (1.0, 100.0),            # [1/s]
}

# what a tune searches by default, per controller (and reaching law for smc)
DEFAULT_TUNED: dict[str, tuple[str, ...]] = {
    'smc:proposed': ('k1', 'k2', 'l1', 'l2', 'lambda1', 'lambda2', 'alpha', 'beta', 'gamma',
                     'p', 'lookahead_time', 'lookahead_filter'),
    'smc:power': ('k1', 'k2', 'l1', 'l2', 'lambda1', 'lambda2', 'alpha_power',
                  'lookahead_time', 'lookahead_filter'),
    'smc:sign': ('k1', 'k2', 'l1', 'l2', 'lambda1', 'lambda2', 'lookahead_time',
                 'lookahead_filter'),
    'kanayama': ('kx', 'ky', 'kth', 'kv', 'kw'),
}


@dataclass(frozen=True)
class ParamBox:
    """One tuned gain: its box [lo, hi] (in the gain's unit) and scale."""

    name: str
    lo: float
    hi: float

    @property
    def log(self) -> bool:
        """Log scale when the box is strictly positive."""
        return self.lo > 0.0

    def decode(self, u: float) -> float:
        """Unit-cube coordinate ``u`` in [0, 1] -> the gain."""
        u = min(1.0, max(0.0, float(u)))
        if self.log:
            return float(math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + u * (self.hi - self.lo))

    def encode(self, val: float) -> float:
        """Gain -> unit-cube coordinate, clipped to [0, 1]."""
        val = min(self.hi, max(self.lo, float(val)))
        if self.hi == self.lo:
            return 0.5
        if self.log:
            return (math.log(val) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (val - self.lo) / (self.hi - self.lo)


def _check_box(name: str, lo: float, hi: float, source: str) -> ParamBox:
    """Check one box against the schema range of ``name``; BadInputError naming it."""
    if name not in PARAM_RANGES or name not in TUNABLE:
        msg = (f'{source}: unknown parameter to tune {name!r}; '
               f'tunable: {", ".join(TUNABLE)}')
        raise BadInputError(msg)
    slo, shi, lo_open, hi_open = PARAM_RANGES[name]
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
        msg = f'{source}: range of {name!r} must be LO:HI with LO < HI, got {lo!r}:{hi!r}'
        raise BadInputError(msg)
    lb, rb = '(' if lo_open else '[', ')' if hi_open else ']'
    if lo < slo or hi > shi or (lo_open and lo == slo) or (hi_open and hi == shi):
        msg = (f'{source}: range {lo!r}:{hi!r} of {name!r} is outside the schema range '
               f'{lb}{slo}, {shi}{rb}')
        raise BadInputError(msg)
    return ParamBox(name, float(lo), float(hi))


def parse_range(text: str) -> tuple[str, float, float]:
    """Parse ``NAME=LO:HI`` (a ``--range`` option)."""
    name, sep, rest = text.partition('=')
    lo_t, sep2, hi_t = rest.partition(':')
    if not (sep and sep2 and name.strip()):
        msg = f'--range must be NAME=LO:HI, got {text!r}'
        raise BadInputError(msg)
    try:
        return name.strip(), float(lo_t), float(hi_t)
    except ValueError:
        msg = f'--range {text!r}: LO and HI must be numbers'
        raise BadInputError(msg) from None


@dataclass(frozen=True)
class ParamSpace:
    """The tuned gains, in order, with their boxes."""

    boxes: tuple[ParamBox, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the tuned gains."""
        return tuple(b.name for b in self.boxes)

    def decode(self, u: Sequence[float] | np.ndarray) -> dict[str, float]:
        """Unit-cube point -> {gain: value}."""
        return {b.name: b.decode(x) for b, x in zip(self.boxes, u)}

    def encode(self, params: ControllerParams) -> np.ndarray:
        """Return the gains of ``params`` as a unit-cube point (clipped into the boxes)."""
        return np.array([b.encode(getattr(params, b.name)) for b in self.boxes])


def build_space(controller: str, law: str, tune: Sequence[str] | None,
                ranges: Mapping[str, tuple[float, float]] | None = None) -> ParamSpace:
    """
    Build the space of a tune: ``tune`` names (default: DEFAULT_TUNED), ``ranges`` overrides.

    Raises BadInputError naming an unknown gain, a gain of another controller, a
    range outside the schema, or a ``--range`` of a gain that is not tuned.
    """
    key = 'kanayama' if controller == 'kanayama' else f'smc:{law}'
    names = list(tune) if tune else list(DEFAULT_TUNED[key])
    ranges = dict(ranges or {})
    kan = {'kx', 'ky', 'kth', 'kv', 'kw'}
    boxes = []
    seen: set[str] = set()
    for name in names:
        if name not in TUNABLE:
            msg = f'--tune: unknown parameter to tune {name!r}; tunable: {", ".join(TUNABLE)}'
            raise BadInputError(msg)
        if name in seen:
            msg = f'--tune: parameter {name!r} named twice'
            raise BadInputError(msg)
        seen.add(name)
        if (controller == 'kanayama') != (name in kan):
            msg = f'--tune: parameter {name!r} has no effect on controller {controller!r}'
            raise BadInputError(msg)
        source = f'--range {name}' if name in ranges else 'default box'
        lo, hi = ranges.pop(name, DEFAULT_BOXES[name])
        boxes.append(_check_box(name, lo, hi, source))
    if ranges:
        bad = next(iter(ranges))
        if bad not in TUNABLE:
            msg = f'--range: unknown parameter to tune {bad!r}; tunable: {", ".join(TUNABLE)}'
        else:
            msg = f'--range: parameter {bad!r} is not tuned (add it to --tune)'
        raise BadInputError(msg)
    return ParamSpace(tuple(boxes))
