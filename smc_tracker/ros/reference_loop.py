"""
The reference publisher's logic without rclpy: clock and odometry in, points out (testable).

:class:`ReferenceScheduler` holds everything the ``reference_publisher``
node decides: the run's duration, when the run starts (``start_mode``: at the
first odometry, at ``start_time`` on the node's clock, or at the first tick;
in lockstep the first odometry stands for the first tick), which reference
holds at a time (after ``duration``: the final pose at rest), the streamed
points (one per tick, or in lockstep one per odometry stamp with the time
snapped to k dt as the offline simulation samples it), when the run is
finished, the poses of ``reference_path`` and the sampled trajectory of the
``trajectory`` topic. The node (``ros/reference_node.py``) only converts
what this class returns into messages and publishes them.

One start for every form of the reference (``docs/interfaces.md``): the
start is decided once, and the trajectory goes out only then, with that
absolute start as its header stamp, so that the controller tracks it from
the same instant. The start the controller announces on
``active_trajectory`` for this trajectory (:meth:`ReferenceScheduler.on_announced`)
is the one truth: a start stamp of 0 ("start now", the decided start was
clock time 0) is resolved by the controller, and a controller that re-times
the trajectory announces the new start; the ``reference`` stream,
``reference_path`` and ``reference_finished`` follow the announced start,
also when it changes.

A point that would carry a non-finite value or a negative stamp is not
handed out (an ``error`` entry in ``log`` says why; the node logs errors
throttled), and it does not finish the run.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping, NamedTuple

from smc_tracker.core.references import Reference, Trajectory
from smc_tracker.core.trajectory import from_reference, SampledTrajectory
from smc_tracker.errors import ParameterError
from smc_tracker.interface import NS, ns_to_sec, sec_to_ns
from smc_tracker.params import trajectory_from

__all__ = ['ReferenceScheduler', 'SchedulerConfig', 'RefPoint', 'Emit', 'START_MODES',
           'build_trajectory', 'scheduler_from_flat']

START_MODES = ('odom', 'time', 'immediate')

# where a relative waypoints.file is looked for, after the working directory
_PKG_CONFIG = Path(__file__).resolve().parents[2] / 'config'


def build_trajectory(flat: Mapping[str, Any]) -> Trajectory:
    """Build the trajectory of a ``reference_publisher`` flat dict (ValueError if invalid)."""
    if flat['trajectory'] == 'waypoints' and flat['waypoints.file']:
        p = Path(flat['waypoints.file'])
        if not p.is_absolute() and not p.exists() and (_PKG_CONFIG / p).exists():
            return trajectory_from(flat, _PKG_CONFIG)
    return trajectory_from(flat, None)


@dataclass(frozen=True)
class SchedulerConfig:
    """Fixed settings of the scheduler (read-only parameters of the node)."""

    dt: float = 0.01                     # [s] tick period; lockstep: snaps stamps to k dt
    lockstep: bool = False
    start_mode: str = 'odom'             # one of START_MODES
    start_time: float = 0.0              # [s] clock time of the start (start_mode time)
    duration: float = 0.0                # [s] of the run; 0 = the trajectory's own
    path_resolution: float = 0.05        # [s] between the poses of reference_path
    trajectory_resolution: float = 0.05  # [s] between the points of the trajectory message

    def __post_init__(self) -> None:
        if self.start_mode not in START_MODES:
            msg = f'start_mode must be one of {", ".join(START_MODES)}, got {self.start_mode!r}'
            raise ParameterError(msg, 'start_mode')

    @classmethod
    def from_flat(cls, f: Mapping[str, Any]) -> SchedulerConfig:
        """Build the settings from a ``reference_publisher`` flat parameter dict."""
        return cls(dt=float(f['dt']), lockstep=bool(f['lockstep']),
                   start_mode=str(f['start_mode']), start_time=float(f['start_time']),
                   duration=float(f['duration']), path_resolution=float(f['path_resolution']),
                   trajectory_resolution=float(f['trajectory_resolution']))


class RefPoint(NamedTuple):
    """One streamed reference point: header stamp, time from the start, the reference."""

    stamp: int                           # [ns] header stamp (the time at which it holds)
    from_start: int                      # [ns] time_from_start
    ref: Reference


class Emit(NamedTuple):
    """
    What one call publishes.

    ``points`` on ``reference``; ``finished``: the run just ended (``true`` on
    ``reference_finished``); ``trajectory``: the start was just decided, the
    trajectory goes out now (:meth:`ReferenceScheduler.trajectory`);
    ``path``: ``reference_path`` again, stamped from the start
    (:meth:`ReferenceScheduler.start_ns`); ``unfinished``: a later start made
    the run not over any more (``false`` on ``reference_finished``).
    """

    points: tuple[RefPoint, ...] = ()
    finished: bool = False
    trajectory: bool = False
    path: bool = False
    unfinished: bool = False


_NOTHING = Emit()
_STARTED = Emit(trajectory=True, path=True)
_MATCH_TOL = 1e-6        # [m, rad, s] a trajectory point equal to ours (after the round trip)


class ReferenceScheduler:
    """The reference_publisher's decisions; ``log`` collects (level, text) for the node."""

    def __init__(self, traj: Trajectory, cfg: SchedulerConfig) -> None:
        """Schedule ``traj``; ParameterError (``duration``) when the run's duration is not > 0."""
        self.traj = traj
        self.cfg = cfg
        self.duration: float = cfg.duration if cfg.duration > 0.0 else float(traj.duration)
        if not self.duration > 0.0:
            msg = 'parameter duration must be > 0 [s]'
            raise ParameterError(msg, 'duration')
        self.t_start_ns: int | None = None   # [ns] clock time of the start, decided here
        self.announced_ns: int | None = None  # [ns] the start the controller announced
        if cfg.start_mode == 'time':
            self.t_start_ns = sec_to_ns(cfg.start_time)
        self.finished = False
        self.log: list[tuple[str, str]] = []
        self._sampled: SampledTrajectory | None = None

    @property
    def start_ns(self) -> int | None:
        """
        Return the start [ns] every form of the reference follows (None: not decided).

        The controller's announced start once there is one, else the start
        decided here.
        """
        return self.announced_ns if self.announced_ns is not None else self.t_start_ns

    def begin(self) -> Emit:
        """At the node's start: the trajectory goes out now when its start is known already."""
        return _STARTED if self.t_start_ns is not None else _NOTHING

    def _decide(self, start_ns: int, why: str) -> Emit:
        self.t_start_ns = start_ns
        self.log.append(('info', f'{why}: start at {ns_to_sec(start_ns):.3f} s'))
        return _STARTED

    # the whole trajectory ---------------------------------------------------------------
    def path(self) -> list[Reference]:
        """Return the poses of ``reference_path``: every ``path_resolution`` up to the end."""
        res = self.cfg.path_resolution
        n = max(1, int(math.ceil(self.duration / res)))
        return [self.traj.sample(min(i * res, self.duration)) for i in range(n + 1)]

    def sampled(self) -> SampledTrajectory:
        """Return the ``trajectory`` message's content (ValueError if it cannot be sampled)."""
        if self._sampled is None:
            self._sampled = from_reference(self.traj, self.duration,
                                           self.cfg.trajectory_resolution)
        return self._sampled

    def trajectory(self) -> tuple[SampledTrajectory, int]:
        """
        Return the ``trajectory`` message's content and its header stamp [ns].

        The stamp is the decided start (absolute clock time); 0 while it is
        not decided, or when it is clock time 0: "start when the controller
        first steps with it", the start then being the one it announces.
        ValueError if it cannot be sampled.
        """
        return self.sampled(), self.t_start_ns or 0

    def is_ours(self, traj: SampledTrajectory) -> bool:
        """Say whether ``traj`` (as received back, e.g. on ``active_trajectory``) is ours."""
        try:
            mine = self.sampled().points
        except ValueError:
            return False
        pts = traj.points
        if len(pts) != len(mine):
            return False
        tol = _MATCH_TOL
        return all(abs(a.t - b.t) <= tol and abs(a.x - b.x) <= tol and abs(a.y - b.y) <= tol
                   and abs(math.remainder(a.theta - b.theta, 2.0 * math.pi)) <= tol
                   for a, b in zip(pts, mine))

    def on_announced(self, start_ns: int, ours: bool, now: int) -> Emit:
        """
        Take the start [ns] the controller announced on ``active_trajectory`` at clock ``now``.

        ``ours``: the announced trajectory is this publisher's
        (:meth:`is_ours`); another one (a plan, another client's) changes
        nothing here. The stream, the path and ``reference_finished`` follow
        the announced start from now on, also when it changes again. An
        announcement before the trajectory was sent, or of a start before the
        one sent, is an earlier run's (the topic is latched): ignored.
        """
        if not ours:
            self.log.append(('info', 'active_trajectory is not this reference: its start '
                                     'is not followed'))
            return _NOTHING
        if self.t_start_ns is None or start_ns < self.t_start_ns:
            # not sent yet, or before the start sent: an earlier run's (latched) announcement
            return _NOTHING
        if start_ns == self.start_ns:
            self.announced_ns = start_ns
            return _NOTHING
        old = self.start_ns
        self.announced_ns = start_ns
        was = 'undecided' if old is None else f'{ns_to_sec(old):.3f} s'
        self.log.append(('info', f'the controller tracks from {ns_to_sec(start_ns):.3f} s '
                                 f'(was {was}): the reference follows'))
        unfinished = self.finished and ns_to_sec(now - start_ns) < self.duration
        if unfinished:
            self.finished = False
        return Emit(path=True, unfinished=unfinished)

    def reference_at(self, t: float) -> Reference:
        """Return the reference at run time ``t`` [s]; after ``duration``: final pose, at rest."""
        if t <= self.duration:
            return self.traj.sample(t)
        r = self.traj.sample(self.duration)
        return Reference(t, r.x, r.y, r.theta, 0.0, 0.0, 0.0, 0.0)

    # inputs -----------------------------------------------------------------------------
    def _emit(self, t: float, stamp_ns: int, from_start_ns: int) -> Emit:
        ref = self.reference_at(t)
        for i, v in enumerate(float(c) for c in ref):
            if not math.isfinite(v):
                self.log.append(('error', f'reference not published: reference[{i}] = {v!r} '
                                          'is not finite: message not published'))
                return _NOTHING
        if stamp_ns < 0:
            self.log.append(('error', f'reference not published: stamp must be >= 0 ns, '
                                      f'got {stamp_ns!r}'))
            return _NOTHING
        return Emit((RefPoint(stamp_ns, from_start_ns, ref),), self._end(t))

    def _end(self, t: float) -> bool:
        """Say whether run time ``t`` [s] ends the run now (true once), and log it."""
        done = t >= self.duration and not self.finished
        if done:
            self.finished = True
            self.log.append(('info', f'reference finished at t = {t:.3f} s'))
        return done

    def on_odometry(self, stamp: int) -> Emit:
        """
        Take the stamp [ns] of a valid odometry message.

        Lockstep: answer it with the reference at the same stamp, the time
        from the start snapped to k dt (nothing before the start); the first
        odometry starts the run with ``start_mode`` odom and immediate.
        Otherwise it starts the run with ``start_mode: odom`` (and hands out
        the point at the start, stamped with this odometry's stamp).
        """
        if self.cfg.lockstep:
            if stamp < 0:
                return self._emit(0.0, stamp, 0)   # refused, the error logged
            started = _NOTHING
            if self.t_start_ns is None:
                started = self._decide(stamp, 'odometry seen')
            start = self.start_ns
            assert start is not None
            rel = stamp - start
            if rel < 0:
                return started
            k = int(round(rel / (self.cfg.dt * NS)))
            out = self._emit(k * self.cfg.dt, stamp, rel)
            return out._replace(trajectory=started.trajectory, path=started.path)
        if self.t_start_ns is None and self.cfg.start_mode == 'odom':
            self._decide(stamp, 'odometry seen')
            # the point at the start itself: the stream covers this odometry too
            return self._emit(0.0, stamp, 0)._replace(trajectory=True, path=True)
        return _NOTHING

    def waits_for_odometry(self) -> bool:
        """Say whether the start (and so the trajectory) waits for the first odometry."""
        c = self.cfg
        return self.t_start_ns is None and (c.start_mode == 'odom'
                                            or (c.lockstep and c.start_mode != 'time'))

    def wants_odometry(self) -> bool:
        """Say whether an odometry message can change anything (lockstep, or the start due)."""
        return self.cfg.lockstep or (self.t_start_ns is None and self.cfg.start_mode == 'odom')

    def tick(self, now: int, point: bool = True) -> Emit:
        """
        Timer tick at clock time ``now`` [ns] (not lockstep): the point that holds now.

        ``point`` False (nobody reads the points): no point is sampled, only
        the end is kept track of (``finished`` at the same tick as with points).
        """
        started = _NOTHING
        if self.cfg.lockstep:
            return _NOTHING   # lockstep streams on odometry (on_odometry)
        if self.t_start_ns is None:
            if self.cfg.start_mode != 'immediate':
                return _NOTHING
            started = self._decide(now, 'first tick')
        start = self.start_ns
        assert start is not None
        if now < start:
            return started
        rel = now - start
        if not point:
            return Emit((), self._end(ns_to_sec(rel)), started.trajectory, started.path)
        out = self._emit(ns_to_sec(rel), now, rel)
        return out._replace(trajectory=started.trajectory, path=started.path)


def scheduler_from_flat(f: Mapping[str, Any]) -> ReferenceScheduler:
    """Build the scheduler of a ``reference_publisher`` flat dict (ValueError if invalid)."""
    return ReferenceScheduler(build_trajectory(f), SchedulerConfig.from_flat(f))
