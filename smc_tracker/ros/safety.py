"""
Input validation, staleness and clock-jump logic of the nodes (no rclpy: unit-testable).

The controller node feeds every received message through :func:`check_odometry`
or :func:`check_reference` (plain values, extracted by ``wire/decode.py``):
a non-finite value in any field, an absurd magnitude (beyond :class:`Bounds`),
a quaternion that is not unit (or zero) or a negative stamp raises
:class:`InputError`, and the message is rejected and counted. A
:class:`StampGuard` per input rejects stamps that go backwards; a
:class:`ClockWatch` sees the node's clock jump back (a sim-time reset), after
which the controller re-initialises. :class:`Freshness` measures the age of
an input on a monotonic wall clock, so a frozen sim clock cannot hide a dead
publisher, and :func:`decide_status` turns all that into a status code
(``interface.STATUS_*``). :class:`EventLatch` lets a node log once per event.
:func:`stamp_against_clock` judges a stamp against the node clock (every
message: a far-future or stale stamp is rejected before a :class:`StampGuard`
could take it), and :class:`FollowWatch` sees a robot that does not follow its
velocity commands.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Iterable, Sequence

# controller_state.status: defined in the interface module, re-exported here
from smc_tracker.errors import InputError
from smc_tracker.interface import (STATUS_CLOCK_RESET, STATUS_INPUT_REJECTED, STATUS_NOT_FINITE,
                                   STATUS_ODOM_STALE, STATUS_REFERENCE_STALE, STATUS_SHUTDOWN,
                                   STATUS_TEXT, STATUS_TRACKING, STATUS_WAITING)

__all__ = ['InputError', 'Bounds', 'check_finite', 'check_odometry', 'check_reference',
           'StampGuard', 'ClockWatch', 'Freshness', 'EventLatch', 'decide_status',
           'stamp_against_clock', 'FollowWatch',
           'STATUS_TRACKING', 'STATUS_WAITING', 'STATUS_ODOM_STALE', 'STATUS_REFERENCE_STALE',
           'STATUS_INPUT_REJECTED', 'STATUS_CLOCK_RESET', 'STATUS_SHUTDOWN',
           'STATUS_NOT_FINITE', 'STATUS_TEXT']


@dataclass(frozen=True)
class Bounds:
    """Magnitudes beyond which a received value is absurd (a corrupt message)."""

    position: float = 1e6        # [m] |x|, |y|, |z|
    speed: float = 1e3           # [m/s] any linear velocity component
    rate: float = 1e3            # [rad/s] any angular velocity component
    accel: float = 1e5           # [m/s^2, rad/s^2] reference accelerations
    quat_tol: float = 1e-3       # | |q| - 1 | allowed
    time: float = 1e12           # [s] |time_from_start|


DEFAULT_BOUNDS = Bounds()


def check_finite(what: str, values: Iterable[float]) -> None:
    """Raise InputError if any value is NaN or infinite (``what`` names the field)."""
    for i, v in enumerate(values):
        if not math.isfinite(v):
            msg = f'{what}[{i}] = {v!r} is not finite'
            raise InputError(msg)


def _bound(what: str, values: Sequence[float], lim: float) -> None:
    check_finite(what, values)
    for i, v in enumerate(values):
        if abs(v) > lim:
            msg = f'{what}[{i}] = {v!r} is out of range; valid: [{-lim}, {lim}]'
            raise InputError(msg)


def _unit_quaternion(what: str, q: Sequence[float], tol: float) -> None:
    check_finite(what, q)
    n = math.sqrt(sum(c * c for c in q))
    if abs(n - 1.0) > tol:
        msg = f'{what} = {tuple(q)!r} has norm {n!r}; valid: a unit quaternion (+-{tol})'
        raise InputError(msg)


def _stamp(stamp_ns: int) -> None:
    if stamp_ns < 0:
        msg = f'stamp = {stamp_ns!r} ns is negative; valid: >= 0'
        raise InputError(msg)


def check_odometry(stamp_ns: int, position: Sequence[float], quat: Sequence[float],
                   linear: Sequence[float], angular: Sequence[float],
                   covariance: Sequence[float] = (),
                   bounds: Bounds = DEFAULT_BOUNDS) -> None:
    """
    Check the fields of one Odometry message; raise InputError naming the bad one.

    ``position`` (x, y, z) [m], ``quat`` (x, y, z, w), ``linear`` (vx, vy, vz)
    [m/s], ``angular`` (wx, wy, wz) [rad/s] of the twist, ``covariance``
    (pose and twist, only checked to be finite).
    """
    _stamp(stamp_ns)
    _bound('odom.pose.position', position, bounds.position)
    _unit_quaternion('odom.pose.orientation', quat, bounds.quat_tol)
    _bound('odom.twist.linear', linear, bounds.speed)
    _bound('odom.twist.angular', angular, bounds.rate)
    check_finite('odom.covariance', covariance)


def check_reference(stamp_ns: int, time_from_start: float, position: Sequence[float],
                    quat: Sequence[float], velocity: Sequence[float],
                    acceleration: Sequence[float], bounds: Bounds = DEFAULT_BOUNDS) -> None:
    """
    Check the fields of one reference point; raise InputError naming the bad one.

    ``time_from_start`` [s], ``position`` (x, y, z) [m], ``quat`` (x, y, z, w),
    ``velocity`` (v_r [m/s], w_r [rad/s]), ``acceleration`` (dv_r/dt, dw_r/dt).
    """
    _stamp(stamp_ns)
    _bound('reference.time_from_start', [time_from_start], bounds.time)
    _bound('reference.translation', position, bounds.position)
    _unit_quaternion('reference.rotation', quat, bounds.quat_tol)
    _bound('reference.velocity', velocity, min(bounds.speed, bounds.rate))
    _bound('reference.acceleration', acceleration, bounds.accel)


class StampGuard:
    """Reject stamps that go backwards (equal stamps pass: a resent message)."""

    def __init__(self) -> None:
        """Start with no stamp seen."""
        self.last: int | None = None   # [ns]

    def accept(self, stamp_ns: int) -> bool:
        """Say whether ``stamp_ns`` is not older than the last accepted one (and take it)."""
        if self.last is not None and stamp_ns < self.last:
            return False
        self.last = stamp_ns
        return True

    def reset(self) -> None:
        """Forget the last stamp (after a clock reset)."""
        self.last = None


class ClockWatch:
    """See the node's clock jump backwards (a sim-time reset, /clock restarted)."""

    def __init__(self, tolerance_ns: int = 0) -> None:
        """Backward steps up to ``tolerance_ns`` [ns] are not a jump."""
        self.tolerance_ns = tolerance_ns
        self.last: int | None = None

    def update(self, now_ns: int) -> bool:
        """Take the clock reading ``now_ns``; True when it went back since the last one."""
        jumped = self.last is not None and now_ns < self.last - self.tolerance_ns
        self.last = now_ns
        return jumped


class Freshness:
    """Age of an input on a monotonic clock (seconds; the caller passes the time)."""

    def __init__(self) -> None:
        """Start with nothing received."""
        self.last: float | None = None  # [s] monotonic time of the last valid message

    def note(self, now: float) -> None:
        """Record a valid message at monotonic time ``now`` [s]."""
        self.last = now

    def stale(self, now: float, timeout: float) -> bool:
        """Say whether the input is older than ``timeout`` [s] (0 disables; never seen: no)."""
        return timeout > 0.0 and self.last is not None and now - self.last > timeout

    def reset(self) -> None:
        """Forget the last arrival."""
        self.last = None


class EventLatch:
    """Log once per event: :meth:`enter` is True only when the status changes."""

    def __init__(self, initial: int | None = None) -> None:
        """Start in ``initial`` (None: the first status is a change)."""
        self.current = initial

    def enter(self, status: int) -> bool:
        """Move to ``status``; True when it differs from the previous one."""
        changed = status != self.current
        self.current = status
        return changed


def decide_status(have_odom: bool, have_ref: bool, odom_stale: bool, ref_stale: bool,
                  rejected_pending: bool) -> int:
    """
    Return the status of one control period (first match wins).

    Rejected input (the latest message of an input was refused) > odometry
    stale > reference stale > waiting (an input never arrived) > tracking.
    """
    if rejected_pending:
        return STATUS_INPUT_REJECTED
    if odom_stale:
        return STATUS_ODOM_STALE
    if ref_stale:
        return STATUS_REFERENCE_STALE
    if not (have_odom and have_ref):
        return STATUS_WAITING
    return STATUS_TRACKING


def stamp_against_clock(stamp_ns: int, now_ns: int, tolerance_ns: int) -> str:
    """
    Judge a stamp [ns] against the clock ``now_ns`` [ns]: '' if within ``tolerance_ns``.

    Otherwise the reason it is refused: ahead of the clock (a far-future
    stamp, which a :class:`StampGuard` would keep as its last one and so
    reject every later message), or behind it (a stale message, or a stamp
    never set: 0).
    """
    if stamp_ns > now_ns + tolerance_ns:
        return (f'stamp {stamp_ns} ns is {(stamp_ns - now_ns) * 1e-9:.3f} s ahead of the '
                f'clock ({now_ns} ns); valid: within {tolerance_ns * 1e-9} s of it')
    if stamp_ns < now_ns - tolerance_ns:
        unset = ' (a stamp never set)' if stamp_ns == 0 else ''
        return (f'stamp {stamp_ns} ns{unset} is {(now_ns - stamp_ns) * 1e-9:.3f} s behind '
                f'the clock ({now_ns} ns); valid: within {tolerance_ns * 1e-9} s of it')
    return ''


class FollowWatch:
    """
    See a robot that does not follow its linear velocity commands (cmd_vel).

    Each command asks the measured speed plus a change (the law's acceleration
    times the period). Over the last ``window`` [s] of odometry time the watch
    compares the changes asked with the change of the measured speed: the robot
    is not following once more than ``tolerance`` [m/s] was asked and less
    than ``share`` of it was made (a blocked or slipping robot makes none), and
    follows again once it makes twice that share or is asked less than half
    the tolerance (the hysteresis keeps a window near the bounds from
    flapping). A
    robot whose commands arrive n periods late makes 1 / (n + 1) of the change
    asked (each command starts from a measured speed n periods old), so the
    default share (1/10) leaves room for a latency of about 6 periods. The window
    keeps at most
    ``max_entries`` steps (a burst of odometry), with a running sum: constant
    cost per step. It judges each window afresh, so it cannot wind up.
    """

    def __init__(self, tolerance: float, window: float = 0.3, share: float = 0.1,
                 max_entries: int = 4096) -> None:
        """Count a window asking over ``tolerance`` [m/s] and making < ``share``: not following."""
        self.tolerance = tolerance
        self.window_ns = int(round(window * 1e9))
        self.share = share
        self.max_entries = max_entries
        self.steps: deque[tuple[int, float, float]] = deque()   # stamp [ns], v, change asked
        self.asked_sum = 0.0          # [m/s] sum of the changes asked in the window
        self.not_following = False
        self.shortfall = (0.0, 0.0)   # [m/s] (asked, made) of the last judged window

    def update(self, stamp_ns: int, v_measured: float) -> bool | None:
        """Take the measured speed [m/s]; the new state when it changed, else None."""
        if self.tolerance <= 0.0 or not self.steps:
            return None
        while len(self.steps) > 1 and self.steps[1][0] <= stamp_ns - self.window_ns:
            self.asked_sum -= self.steps.popleft()[2]
        first = self.steps[0]
        if first[0] > stamp_ns - self.window_ns:
            return None   # less than a window yet
        asked = self.asked_sum
        made = v_measured - first[1] if asked >= 0.0 else first[1] - v_measured
        if self.not_following:   # hysteresis: leave at twice the share, or half the asked
            off = abs(asked) > 0.5 * self.tolerance and made < 2.0 * self.share * abs(asked)
        else:
            off = abs(asked) > self.tolerance and made < self.share * abs(asked)
        if off != self.not_following:
            self.not_following = off
            self.shortfall = (asked, v_measured - first[1])
            return off
        return None

    def asked(self, stamp_ns: int, v_measured: float, dv: float) -> None:
        """Record the step at ``stamp_ns``: the measured speed and the change [m/s] asked."""
        if self.tolerance <= 0.0:
            return
        self.steps.append((stamp_ns, v_measured, dv))
        self.asked_sum += dv
        if len(self.steps) > self.max_entries:
            self.asked_sum -= self.steps.popleft()[2]

    def forget(self) -> None:
        """Start again from the next step (after a stop); the state stays until judged."""
        self.steps.clear()
        self.asked_sum = 0.0
