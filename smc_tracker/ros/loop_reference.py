"""
Which reference holds at an odometry stamp: the trajectory in force, or the streamed points.

:class:`ReferenceSelection` is the part of
:class:`~smc_tracker.ros.controller_loop.ControllerLoop` (no rclpy) that takes
the reference inputs and samples them.

Reference input (``reference_input``):

``trajectory`` (default)
    whole trajectories (:class:`~smc_tracker.core.trajectory.SampledTrajectory`)
    from the ``trajectory`` topic, or made from a ``plan`` (nav_msgs/Path) by
    :mod:`smc_tracker.core.path_timing`. Each is sampled at the stamp of every
    odometry message. A start stamp of 0 means "start on the controller's
    first step with it" (the JointTrajectory "start now"); any other stamp is
    the absolute start: a future one is waited for, one already past is
    sampled at the odometry stamp (t = stamp - start: tracking joins the
    trajectory where it is by then, it is not re-based to the step that first
    sees it). The resolved start is announced (``on_activate``: the node
    republishes the trajectory with it on ``active_trajectory``), and is the
    one every streamed or recorded form of the reference follows
    (``docs/interfaces.md``, "One start"). A new trajectory replaces the
    current one from its start; the controller memory carries over and the
    cmd_vel command starts from the measured speed, so the commands do not jump
    beyond what the new reference asks. After the end of a
    trajectory the reference is its last pose at rest: it is held, never stale.
``points``
    the streamed one-point ``reference`` messages of an external generator,
    kept by stamp in a short buffer and interpolated at the odometry stamp
    (:func:`smc_tracker.core.trajectory.interpolate`), never "the latest".
    Once ``reference_finished`` is true, the last point is held at rest (the
    stream may stop: that is not a stale reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import interpolate, SampledTrajectory
from smc_tracker.ros import safety

__all__ = ['ActiveTrajectory', 'ReferenceSelection']

NS = 1_000_000_000
_POINT_BUFFER = 200      # points kept by stamp (points input)


@dataclass
class ActiveTrajectory:
    """A received trajectory: its start [ns] (None = at the first step with it)."""

    traj: SampledTrajectory
    start: int | None
    frame: str
    source: str                        # 'trajectory' or 'plan'
    seq: int                           # order of arrival
    on_receipt: bool = False           # header stamp 0: starts on the first step with it
    announced: int | None = None       # start [ns] last reported (and republished)


class ReferenceSelection:
    """The reference inputs of the controller's loop and the reference at a stamp."""

    cfg: Any                            # the loop's LoopConfig
    log: list[tuple[str, str]]
    rejected: int
    trajs: list[ActiveTrajectory]
    seq: int
    points: list[tuple[int, Reference]]
    odom_frame: str
    last_answered: int | None
    ref_guard: safety.StampGuard
    ref_fresh: safety.Freshness
    ref_rejected: bool
    finished: bool
    warp: Any
    on_activate: Callable[[ActiveTrajectory], None] | None

    def reject(self, what: str, reason: str) -> None:
        """Count a rejected message (the loop's)."""
        raise NotImplementedError

    def on_trajectory(self, start: int, frame: str, traj: SampledTrajectory,
                      source: str = 'trajectory') -> None:
        """Take a valid trajectory starting at ``start`` [ns] (0: on the first step with it)."""
        if self.odom_frame and frame and frame != self.odom_frame:
            self.trajectory_error(source, f'frame_id {frame!r} is not the odometry frame '
                                          f'{self.odom_frame!r}')
            return
        self.seq += 1
        at = None if start == 0 else start
        self.trajs.append(ActiveTrajectory(traj, at, frame, source, self.seq, at is None))
        when = ('on the next control step' if at is None
                else f'at {at / NS:.3f} s')
        self.log.append(('info', f'{source}: {len(traj.points)} points, {traj.duration:.3f} s,'
                                 f' frame {frame!r}, starts {when}'))

    def trajectory_error(self, source: str, reason: str) -> None:
        """Log a trajectory that is refused (it is not tracked)."""
        self.rejected += 1
        keep = ' (the current one goes on)' if self.trajs else ' (no motion)'
        self.log.append(('error', f'{source} refused: {reason}{keep}'))

    def on_reference_point(self, stamp: int, ref: Reference, wall: float) -> None:
        """Take a valid streamed reference point (points input)."""
        if self.cfg.lockstep and self.last_answered is not None and stamp <= self.last_answered:
            return
        if not self.ref_guard.accept(stamp):
            self.reject('reference', f'stamp {stamp} ns before the last one '
                                     f'({self.ref_guard.last} ns)')
            return
        self.ref_rejected = False
        self.points.append((stamp, ref))
        if len(self.points) > _POINT_BUFFER:
            del self.points[:len(self.points) - _POINT_BUFFER]
        self.ref_fresh.note(wall)

    def on_finished(self, finished: bool) -> None:
        """Take ``reference_finished`` (points input): the last point is then held at rest."""
        if finished and not self.finished:
            self.log.append(('info', 'reference finished: holding its last pose'))
        self.finished = finished

    def _current(self, stamp: int) -> ActiveTrajectory | None:
        """Return the trajectory in force at ``stamp`` [ns]; start the pending one if due."""
        if not self.trajs:
            return None
        newest = self.trajs[-1]
        if (len(self.trajs) == 1 and newest.start is not None and newest.start <= stamp
                and newest.announced == newest.start):
            return newest   # the usual step: one trajectory, started and announced
        if newest.start is None:
            newest.start = stamp
        due = [a for a in self.trajs if a.start is not None and a.start <= stamp]
        if not due:
            return None
        cur = max(due, key=lambda a: a.seq)
        changed = self.trajs[0] is not cur
        self.trajs = [a for a in self.trajs if a.seq >= cur.seq]
        if changed or cur.announced != cur.start:
            cur.announced = cur.start
            assert cur.start is not None
            self.log.append(('info', f'tracking the {cur.source} from {cur.start / NS:.3f} s'))
            if self.on_activate is not None:
                self.on_activate(cur)
        return cur

    def have_reference(self) -> bool:
        """Say whether a reference input arrived (a trajectory or points)."""
        if self.cfg.reference_input == 'points':
            return bool(self.points)
        return bool(self.trajs)

    def reference_at(self, stamp: int) -> Reference | None:
        """Return the reference at odometry stamp ``stamp`` [ns] (None: none holds yet)."""
        if self.cfg.reference_input == 'points':
            return self._point_at(stamp)
        cur = self._current(stamp)
        if cur is None:
            return None
        assert cur.start is not None
        rel = stamp - cur.start
        if self.cfg.lockstep:
            dt_ns = self.cfg.dt * NS
            t = int(round(rel / dt_ns)) * self.cfg.dt
        else:
            t = rel / NS
        if self.warp is not None:   # a speed limit re-timed it (ros/speed_limit.py)
            tau, scale = self.warp.tau(t)
            return self.warp.sample(cur.traj.sample(tau), scale)
        return cur.traj.sample(t)

    def trajectory_over(self, stamp: int) -> bool:
        """Say whether the reference at ``stamp`` [ns] is past its end (its last pose, at rest)."""
        if self.cfg.reference_input == 'points':
            return self.finished and bool(self.points) and self.points[-1][0] <= stamp
        if not self.trajs:
            return False
        cur = self.trajs[-1] if self.trajs[-1].start is not None else None
        if cur is None or cur.start is None or cur.start > stamp:
            return False
        t = (stamp - cur.start) / NS
        return (self.warp.tau(t)[0] if self.warp is not None else t) > cur.traj.duration

    def _point_at(self, stamp: int) -> Reference | None:
        pts = self.points
        if not pts:
            return None
        if self.cfg.lockstep and pts[-1][0] < stamp:
            return None   # wait for the point of this stamp
        for i in range(len(pts) - 1, -1, -1):
            if pts[i][0] <= stamp:
                s0, p = pts[i]
                if s0 == stamp:
                    return p
                if i + 1 < len(pts):
                    s1, q = pts[i + 1]
                    # interpolate in the buffer's own time axis (the stamps)
                    t = p.t + (stamp - s0) / NS
                    q_t = p.t + (s1 - s0) / NS
                    return interpolate(p, q._replace(t=q_t), t)
                if self.finished:   # the generator is done: its last pose, at rest
                    return Reference(p.t + (stamp - s0) / NS, p.x, p.y, p.theta,
                                     0.0, 0.0, 0.0, 0.0)
                # newer than the newest point: the arc of its velocities (short, stale-guarded)
                return interpolate(p, p._replace(t=p.t + 1.0), p.t + (stamp - s0) / NS, 'arc')
        s1, q = pts[0]
        return q._replace(t=q.t + (stamp - s1) / NS)
