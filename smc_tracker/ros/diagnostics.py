"""
``/diagnostics`` messages of the controller and the simulated robot (a pure helper).

:func:`loop_status` turns what a node knows about its loop (its status, the
age of each input, the tracking error, the share of saturated steps, the rate
it held against the nominal one) into one ``diagnostic_msgs/DiagnosticStatus``
with the level rqt_robot_monitor and diagnostic_aggregator expect:

- ``STALE``: an input was never received (nothing to judge yet);
- ``ERROR``: an input older than ``limits.input_error_age``, a tracking error
  at or above ``limits.tracking_error``, a rate below ``limits.rate_error`` of
  the nominal one, a non-finite value, or a status named in
  ``limits.error_statuses``;
- ``WARN``: the same against the ``*_warn`` limits, a saturated share at or
  above ``limits.saturation_warn``, or a status named in ``limits.warn_statuses``;
- ``OK`` otherwise.

The rate is judged over the part of its window (``rate_window``) before the
oldest input's last message: a loop paced by an input that stopped holds no
step after it, which the input's age judges already (late, then stale at
``limits.input_error_age``); counted against the rate too, the gap would
raise an ERROR before the input is stale. An age as long as the window
leaves the rate unjudged.

The message lists every reason of the level; the values are in ``values``
(ages and errors with their units). :func:`diagnostic_array` wraps statuses
into the ``DiagnosticArray`` to publish (1 Hz), :class:`RateMeter` measures
the rate held. No ROS node is needed: the functions are unit-tested alone.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Iterable, Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from smc_tracker.errors import BadConfigError

__all__ = ['OK', 'WARN', 'ERROR', 'STALE', 'LEVEL_NAMES', 'DiagnosticLimits', 'RateMeter',
           'loop_status', 'diagnostic_array']

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
_RANK = {OK: 0, WARN: 1, ERROR: 2, STALE: 3}


@dataclass(frozen=True)
class DiagnosticLimits:
    """Where the levels change; ages in s, errors in m, shares and rates as fractions."""

    input_warn_age: float = 0.1      # [s] an input this old: WARN
    input_error_age: float = 0.5     # [s] an input this old: ERROR (stale)
    tracking_warn: float = 0.5       # [m] position error: WARN
    tracking_error: float = 2.0      # [m] position error: ERROR
    saturation_warn: float = 0.5     # share of the steps with a saturated command: WARN
    rate_warn: float = 0.95          # rate held / nominal below this: WARN
    rate_error: float = 0.5          # rate held / nominal below this: ERROR
    error_statuses: frozenset[str] = field(default_factory=lambda: frozenset({'fault'}))
    warn_statuses: frozenset[str] = field(
        default_factory=lambda: frozenset({'robot not following'}))

    def __post_init__(self) -> None:
        """Check the limits (positive, ordered)."""
        for name in ('input_warn_age', 'input_error_age', 'tracking_warn', 'tracking_error'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                msg = f'DiagnosticLimits.{name} must be finite and > 0, got {val!r}'
                raise BadConfigError(msg)
        if self.input_error_age < self.input_warn_age:
            msg = (f'DiagnosticLimits.input_error_age ({self.input_error_age!r}) must be >= '
                   f'input_warn_age ({self.input_warn_age!r})')
            raise BadConfigError(msg)
        if self.tracking_error < self.tracking_warn:
            msg = (f'DiagnosticLimits.tracking_error ({self.tracking_error!r}) must be >= '
                   f'tracking_warn ({self.tracking_warn!r})')
            raise BadConfigError(msg)
        for name in ('saturation_warn', 'rate_warn', 'rate_error'):
            val = getattr(self, name)
            if not 0.0 <= val <= 1.0:
                msg = f'DiagnosticLimits.{name} must be in [0, 1], got {val!r}'
                raise BadConfigError(msg)
        if self.rate_error > self.rate_warn:
            msg = (f'DiagnosticLimits.rate_error ({self.rate_error!r}) must be <= rate_warn '
                   f'({self.rate_warn!r})')
            raise BadConfigError(msg)


class RateMeter:
    """Events per second over the last ``window`` seconds (timestamps from any clock)."""

    def __init__(self, window: float = 1.0) -> None:
        """Measure over ``window`` [s] (> 0)."""
        if not (math.isfinite(window) and window > 0.0):
            msg = f'RateMeter window must be finite and > 0 [s], got {window!r}'
            raise BadConfigError(msg)
        self.window = float(window)
        self._times: deque[float] = deque()
        self._first: float | None = None

    def tick(self, t: float) -> None:
        """Count one event at ``t`` [s]."""
        if self._first is None:
            self._first = t
        self._times.append(t)
        self._drop(t)

    def _drop(self, now: float) -> None:
        while self._times and self._times[0] <= now - self.window:
            self._times.popleft()

    def rate(self, now: float) -> float | None:
        """Events per second in ``(now - window, now]``; None before one window has passed."""
        if self._first is None or now - self._first < self.window:
            return None
        self._drop(now)
        return len(self._times) / self.window


def _fmt(val: float | None, unit: str) -> str:
    if val is None:
        return 'never'
    return f'{val:.6g} {unit}'.strip()


def loop_status(name: str, hardware_id: str, status: str,
                input_ages: Mapping[str, float | None], tracking_error: float | None = None,
                saturation: float | None = None, rate: float | None = None,
                nominal_rate: float | None = None,
                limits: DiagnosticLimits | None = None,
                extra: Mapping[str, str] | None = None,
                rate_window: float = 1.0) -> DiagnosticStatus:
    """
    Build the DiagnosticStatus of one node's loop.

    ``name``: e.g. ``'smc_controller: control loop'`` (the aggregator groups by
    it); ``status``: the node's own state (``tracking``, ``waiting``, ...);
    ``input_ages``: input -> age of its last message [s], None if never
    received; ``tracking_error`` [m]; ``saturation``: share of the recent
    steps whose command was saturated (0-1); ``rate`` / ``nominal_rate``
    [Hz]: the rate held and the one configured, ``rate_window`` [s] the span
    ``rate`` was counted over (:class:`RateMeter`'s window). None = not known
    (not judged).
    """
    lim = limits or DiagnosticLimits()
    if not (math.isfinite(rate_window) and rate_window > 0.0):
        msg = f'loop_status rate_window must be finite and > 0 [s], got {rate_window!r}'
        raise BadConfigError(msg)
    level = OK
    reasons: list[str] = []

    def raise_to(lvl: bytes, why: str) -> None:
        nonlocal level
        if _RANK[lvl] > _RANK[level]:
            level = lvl
        reasons.append(why)

    for inp, age in input_ages.items():
        if age is None:
            raise_to(STALE, f'no {inp} received yet')
        elif not math.isfinite(age):
            raise_to(ERROR, f'{inp} age is not finite ({age!r})')
        elif age >= lim.input_error_age:
            raise_to(ERROR, f'{inp} stale ({age:.3g} s old)')
        elif age >= lim.input_warn_age:
            raise_to(WARN, f'{inp} late ({age:.3g} s old)')
    if status in lim.error_statuses:
        raise_to(ERROR, f'status {status}')
    elif status in lim.warn_statuses:
        raise_to(WARN, f'status {status}')
    if tracking_error is not None:
        if not math.isfinite(tracking_error):
            raise_to(ERROR, f'tracking error not finite ({tracking_error!r})')
        elif tracking_error >= lim.tracking_error:
            raise_to(ERROR, f'tracking error {tracking_error:.3g} m')
        elif tracking_error >= lim.tracking_warn:
            raise_to(WARN, f'tracking error {tracking_error:.3g} m')
    if saturation is not None and saturation >= lim.saturation_warn:
        raise_to(WARN, f'saturated {100.0 * saturation:.0f} % of the steps')
    gap = max((age for age in input_ages.values()
               if age is not None and math.isfinite(age) and age > 0.0), default=0.0)
    if rate is not None and nominal_rate and gap < rate_window:
        before = rate * rate_window / (rate_window - gap)   # [Hz] before the gap
        held = before / nominal_rate
        if held < lim.rate_error:
            raise_to(ERROR, f'rate {before:.4g} Hz of {nominal_rate:.4g} Hz')
        elif held < lim.rate_warn:
            raise_to(WARN, f'rate {before:.4g} Hz of {nominal_rate:.4g} Hz')
    values = [KeyValue(key='status', value=status)]
    values += [KeyValue(key=f'{inp} age', value=_fmt(age, 's')) for inp, age in input_ages.items()]
    if tracking_error is not None:
        values.append(KeyValue(key='tracking error', value=_fmt(tracking_error, 'm')))
    if saturation is not None:
        values.append(KeyValue(key='saturation', value=f'{100.0 * saturation:.3g} %'))
    if rate is not None:
        values.append(KeyValue(key='rate', value=_fmt(rate, 'Hz')))
    if nominal_rate is not None:
        values.append(KeyValue(key='nominal rate', value=_fmt(nominal_rate, 'Hz')))
    values += [KeyValue(key=k, value=v) for k, v in (extra or {}).items()]
    message = status if level == OK else f'{status}: {"; ".join(reasons)}'
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=values)


def diagnostic_array(stamp: Time, statuses: Iterable[DiagnosticStatus]) -> DiagnosticArray:
    """Wrap ``statuses`` into the DiagnosticArray to publish on ``/diagnostics``."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg
