"""
Reference publisher node (``reference_publisher``).

Publishes the whole configured trajectory once on ``trajectory``
(``MultiDOFJointTrajectory``, transient local: points every
``trajectory_resolution`` plus the reference's velocity steps and knots, each
with pose, (v_r, w_r) and (dv_r/dt, dw_r/dt); header stamp 0 = "start when
the controller first steps with it", or ``start_time`` with ``start_mode:
time``), which is what the controller tracks. For monitoring and bags it
also streams the reference state at its own clock (one point stamped with
the time at which it holds) every ``dt`` on ``reference``, the whole
trajectory as ``reference_path`` (``nav_msgs/Path``, transient local) and
``reference_finished`` (``std_msgs/Bool``, transient local: false, then true
once the run's ``duration`` is over; afterwards the final pose is held at rest).

Start: at the first odometry (``start_mode: odom``, the robot is ready), at
``start_time`` on the node's clock, or at once. With ``lockstep`` it answers
every odometry message with the reference at the same stamp, the time
snapped to k dt exactly as the offline simulation samples it. An odometry
message with a bad field (``ros/safety.py``) is ignored; a reference that
would carry a non-finite value is not published.
"""

from __future__ import annotations

import math
from pathlib import Path as FsPath
from typing import Any

from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from smc_tracker import interface as ifc
from smc_tracker.core.references import Reference, Trajectory
from smc_tracker.core.trajectory import from_reference
from smc_tracker.params import trajectory_from
from smc_tracker.ros import conversions as cv
from smc_tracker.ros import qos as rq
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager, StartupError
from std_msgs.msg import Bool
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['ReferencePublisher', 'main']

# where a relative waypoints.file is looked for, after the working directory
_PKG_CONFIG = FsPath(__file__).resolve().parents[2] / 'config'


def _build_trajectory(flat: dict) -> Trajectory:
    if flat['trajectory'] == 'waypoints' and flat['waypoints.file']:
        p = FsPath(flat['waypoints.file'])
        if not p.is_absolute() and not p.exists() and (_PKG_CONFIG / p).exists():
            return trajectory_from(flat, _PKG_CONFIG)
    return trajectory_from(flat, None)


class ReferencePublisher(Node):
    """Streams the reference trajectory to the controller."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        super().__init__('reference_publisher', **kwargs)
        self.pm: ParameterManager[dict] = ParameterManager(self, 'reference_publisher', dict,
                                                           cli_args=kwargs.get('cli_args'))
        f = self.pm.flat
        try:
            self.traj = _build_trajectory(f)
        except ValueError as exc:
            msg = f'node reference_publisher: {exc}'
            raise StartupError(msg) from None
        self.duration: float = f['duration'] if f['duration'] > 0.0 else float(self.traj.duration)
        if not self.duration > 0.0:
            msg = 'node reference_publisher: parameter duration must be > 0 [s]'
            raise StartupError(msg)
        self.dt: float = f['dt']
        self.lockstep: bool = f['lockstep']
        self.t_start_ns: int | None = None
        if f['start_mode'] == 'time':
            self.t_start_ns = cv.sec_to_ns(f['start_time'])
        self.finished = False
        self.outbox: list[MultiDOFJointTrajectory] = []
        latched = ifc.QOS_LATCHED
        # reliable, depth 10; lockstep answers every odometry message as fast as the loop
        # runs: a deeper history keeps every point for a slower reader (the recorder)
        deep = ifc.qos_stream(self.lockstep)
        with declaring(self.pm):   # the qos_overrides.* parameters
            self.ref_pub = rq.create_publisher(self, MultiDOFJointTrajectory, ifc.REFERENCE,
                                               deep)
            self.path_pub = rq.create_publisher(self, Path, ifc.REFERENCE_PATH, latched)
            self.fin_pub = rq.create_publisher(self, Bool, ifc.REFERENCE_FINISHED, latched)
            self.traj_pub = rq.create_publisher(self, MultiDOFJointTrajectory, ifc.TRAJECTORY,
                                                latched)
            rq.create_subscription(self, Odometry, ifc.ODOM, self._on_odom, deep)
        rq.unused_overrides(self)
        self.fin_pub.publish(Bool(data=False))
        self._publish_path()
        self._publish_trajectory()
        if self.lockstep:
            self.timer = self.create_timer(0.02, self._flush,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.timer = self.create_timer(self.dt, self._tick)
        self.get_logger().info(f'reference_publisher: {f["trajectory"]}, {self.duration} s, '
                               f'dt={self.dt} s, start {f["start_mode"]}, '
                               f'lockstep={self.lockstep}')

    def _publish_path(self) -> None:
        res = self.pm.flat['path_resolution']
        n = max(1, int(math.ceil(self.duration / res)))
        refs = [self.traj.sample(min(i * res, self.duration)) for i in range(n + 1)]
        self.path_pub.publish(cv.path_msg(refs, self.get_clock().now().nanoseconds,
                                          self.pm.flat['frame_id']))

    def _publish_trajectory(self) -> None:
        f = self.pm.flat
        try:
            sampled = from_reference(self.traj, self.duration, f['trajectory_resolution'])
            start = cv.sec_to_ns(f['start_time']) if f['start_mode'] == 'time' else 0
            msg = cv.trajectory_to_msg(sampled, start, f['frame_id'], f['child_frame_id'])
        except ValueError as exc:
            text = f'node reference_publisher: trajectory not published: {exc}'
            raise StartupError(text) from None
        self.traj_pub.publish(msg)
        self.get_logger().info(f'trajectory published: {len(sampled.points)} points, '
                               f'{sampled.duration:.3f} s, start '
                               f'{"on the controller" if start == 0 else f"at {start} ns"}')

    def reference_at(self, t: float) -> Reference:
        """Return the reference at run time ``t`` [s]; after ``duration``: final pose, at rest."""
        if t <= self.duration:
            return self.traj.sample(t)
        r = self.traj.sample(self.duration)
        return Reference(t, r.x, r.y, r.theta, 0.0, 0.0, 0.0, 0.0)

    def _send(self, t: float, stamp_ns: int, from_start_ns: int) -> None:
        f = self.pm.flat
        try:
            msg = cv.reference_to_msg(self.reference_at(t), stamp_ns, from_start_ns,
                                      f['frame_id'], f['child_frame_id'])
        except ValueError as exc:   # non-finite sample or negative stamp: nothing is sent
            self.get_logger().error(f'reference not published: {exc}',
                                    throttle_duration_sec=1.0)
            return
        self.outbox.append(msg)
        self._flush()
        if t >= self.duration and not self.finished:
            self.finished = True
            self.fin_pub.publish(Bool(data=True))
            self.get_logger().info(f'reference finished at t = {t:.3f} s')

    def _flush(self) -> None:
        if self.lockstep and self.outbox and self.ref_pub.get_subscription_count() < 1:
            return
        for msg in self.outbox:
            self.ref_pub.publish(msg)
        self.outbox.clear()

    def _on_odom(self, msg: Odometry) -> None:
        try:
            stamp, _ = cv.odom_to_state(msg)   # a corrupt odometry neither starts nor steps
        except ValueError as exc:
            self.get_logger().warning(f'odometry ignored: {exc}', throttle_duration_sec=1.0)
            return
        if self.lockstep:
            k = int(round(stamp / (self.dt * cv.NS)))
            self._send(k * self.dt, stamp, stamp)
        elif self.t_start_ns is None and self.pm.flat['start_mode'] == 'odom':
            self.t_start_ns = stamp
            self.get_logger().info(f'odometry seen: start at {cv.ns_to_sec(stamp):.3f} s')

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.t_start_ns is None:
            if self.pm.flat['start_mode'] != 'immediate':
                return
            self.t_start_ns = now
        if now < self.t_start_ns:
            return
        rel = now - self.t_start_ns
        self._send(cv.ns_to_sec(rel), now, rel)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``reference_publisher``."""
    raise SystemExit(run_node(ReferencePublisher, 'reference_publisher', args))


if __name__ == '__main__':
    main()
