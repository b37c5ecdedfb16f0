"""
How the controller announces the trajectory it tracks on ``active_trajectory``: serialized once.

Every trajectory the controller starts tracking is republished with its
resolved start stamp (transient local: RViz and bags get the last one). The
message is serialized once per trajectory: a received trajectory's own bytes
are kept, so even a large one costs no conversion; any other (a plan, a
go-to) is serialized once, a large one by the worker thread
(``ros/trajectory_intake.py``: seconds of the control thread for 50,000
points). A new start (a re-timing after a gap) only rewrites the header
stamp in the bytes.
"""

from __future__ import annotations

from typing import Any

from rclpy.serialization import serialize_message
from smc_tracker.ros.controller_loop import ActiveTrajectory
from smc_tracker.ros.trajectory_intake import ASYNC_POINTS, Worker
from smc_tracker.wire import cdr, encode

__all__ = ['Announcer', 'WIRES_KEPT']

WIRES_KEPT = 4   # serialized trajectories kept for their announcements


class Announcer:
    """Publish the tracked trajectory on ``pub`` (an rclpy Publisher) with its start."""

    def __init__(self, pub: Any, worker: Worker, lockstep: bool, logger: Any) -> None:
        """Announce on ``pub``; large ones built on ``worker`` (not in lockstep)."""
        self.pub = pub
        self.worker = worker
        self.lockstep = lockstep
        self.logger = logger
        self.wires: list[tuple[Any, bytes]] = []   # (trajectory, its serialized message)

    def announce(self, act: ActiveTrajectory) -> None:
        """Publish ``act`` with its resolved start."""
        assert act.start is not None
        wire = next((w for t, w in self.wires if t is act.traj), None)
        what = (act.traj, act.start, act.frame)
        if wire is not None:
            self.pub.publish(cdr.with_header_stamp_cdr(wire, act.start))
        elif self.lockstep or len(act.traj.points) <= ASYNC_POINTS:
            self.publish(what)
        else:   # built by the worker: seconds of this thread for 50,000 points
            self.worker.put(lambda: self.publish(what))

    def keep(self, traj: Any, wire: bytes) -> None:
        """Remember the serialized form of a trajectory (the last few)."""
        self.wires.append((traj, wire))
        del self.wires[:-WIRES_KEPT]

    def publish(self, what: tuple[Any, int, str]) -> None:
        """Serialize (trajectory, start [ns], frame), keep it, publish it."""
        traj, start, frame = what
        try:
            wire = serialize_message(encode.trajectory_to_msg(traj, start, frame))
        except ValueError as exc:
            self.logger.error(f'active_trajectory not published: {exc}')
            return
        self.keep(traj, wire)
        self.pub.publish(cdr.with_header_stamp_cdr(wire, start))
