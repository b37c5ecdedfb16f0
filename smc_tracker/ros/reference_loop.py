"""
The reference publisher's logic without rclpy: clock and odometry in, points out (testable).

:class:`ReferenceScheduler` holds everything the ``reference_publisher``
node decides: the run's duration, when the run starts (``start_mode``: at the
first odometry, at ``start_time`` on the node's clock, or at the first tick),
which reference holds at a time (after ``duration``: the final pose at rest),
the streamed points (one per tick, or in lockstep one per odometry stamp with
the time snapped to k dt as the offline simulation samples it), when the run
is finished, the poses of ``reference_path`` and the sampled trajectory of
the ``trajectory`` topic. The node (``ros/reference_node.py``) only converts
what this class returns into messages and publishes them.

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
            raise ValueError(msg)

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
    """What one call publishes: points on ``reference``; ``finished``: the run just ended."""

    points: tuple[RefPoint, ...] = ()
    finished: bool = False


_NOTHING = Emit()


class ReferenceScheduler:
    """The reference_publisher's decisions; ``log`` collects (level, text) for the node."""

    def __init__(self, traj: Trajectory, cfg: SchedulerConfig) -> None:
        """Schedule ``traj``; ValueError when the run's duration is not > 0."""
        self.traj = traj
        self.cfg = cfg
        self.duration: float = cfg.duration if cfg.duration > 0.0 else float(traj.duration)
        if not self.duration > 0.0:
            msg = 'parameter duration must be > 0 [s]'
            raise ValueError(msg)
        self.t_start_ns: int | None = None   # [ns] clock time of the start
        if cfg.start_mode == 'time':
            self.t_start_ns = sec_to_ns(cfg.start_time)
        self.finished = False
        self.log: list[tuple[str, str]] = []

    # the whole trajectory ---------------------------------------------------------------
    def path(self) -> list[Reference]:
        """Return the poses of ``reference_path``: every ``path_resolution`` up to the end."""
        res = self.cfg.path_resolution
        n = max(1, int(math.ceil(self.duration / res)))
        return [self.traj.sample(min(i * res, self.duration)) for i in range(n + 1)]

    def trajectory(self) -> tuple[SampledTrajectory, int]:
        """
        Return the ``trajectory`` message's content and its header stamp [ns].

        Stamp 0 = "start when the controller first steps with it"; with
        ``start_mode: time`` the start time. ValueError if it cannot be sampled.
        """
        c = self.cfg
        sampled = from_reference(self.traj, self.duration, c.trajectory_resolution)
        start = sec_to_ns(c.start_time) if c.start_mode == 'time' else 0
        return sampled, start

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
        snapped to k dt. Otherwise it starts the run with ``start_mode: odom``.
        """
        if self.cfg.lockstep:
            k = int(round(stamp / (self.cfg.dt * NS)))
            return self._emit(k * self.cfg.dt, stamp, stamp)
        if self.t_start_ns is None and self.cfg.start_mode == 'odom':
            self.t_start_ns = stamp
            self.log.append(('info', f'odometry seen: start at {ns_to_sec(stamp):.3f} s'))
        return _NOTHING

    def wants_odometry(self) -> bool:
        """Say whether an odometry message can change anything (lockstep, or the start due)."""
        return self.cfg.lockstep or (self.t_start_ns is None and self.cfg.start_mode == 'odom')

    def tick(self, now: int, point: bool = True) -> Emit:
        """
        Timer tick at clock time ``now`` [ns] (not lockstep): the point that holds now.

        ``point`` False (nobody reads the points): no point is sampled, only
        the end is kept track of (``finished`` at the same tick as with points).
        """
        if self.t_start_ns is None:
            if self.cfg.start_mode != 'immediate':
                return _NOTHING
            self.t_start_ns = now
        if now < self.t_start_ns:
            return _NOTHING
        rel = now - self.t_start_ns
        if not point:
            return Emit((), self._end(ns_to_sec(rel)))
        return self._emit(ns_to_sec(rel), now, rel)


def scheduler_from_flat(f: Mapping[str, Any]) -> ReferenceScheduler:
    """Build the scheduler of a ``reference_publisher`` flat dict (ValueError if invalid)."""
    return ReferenceScheduler(build_trajectory(f), SchedulerConfig.from_flat(f))
