"""
Reference publisher node (``reference_publisher``).

Publishes the whole configured trajectory once on ``trajectory``
(``MultiDOFJointTrajectory``, transient local: points every
``trajectory_resolution`` plus the reference's velocity steps and knots, each
with pose, (v_r, w_r) and (dv_r/dt, dw_r/dt)), which is what the controller
tracks, as soon as the run's start is decided, with that absolute start as
its header stamp (``docs/interfaces.md``, "One start"). For monitoring and
bags it also streams the reference state at its own clock (one point stamped
with the time at which it holds) every ``dt`` on ``reference``, the whole
trajectory as ``reference_path`` (``nav_msgs/Path``, transient local, stamped
with the start: pose stamps start + t; stamp 0 before the start is decided)
and ``reference_finished`` (``std_msgs/Bool``, transient local: false, then
true once the run's ``duration`` is over; afterwards the final pose is held
at rest). All three follow the start the controller announces for this
trajectory on ``active_trajectory``, also when it changes.

Start: at the first odometry (``start_mode: odom``, the robot is ready), at
``start_time`` on the node's clock, or at once. With ``lockstep`` it answers
every odometry message with the reference at the same stamp, the time from
the start snapped to k dt exactly as the offline simulation samples it (the
first odometry starts the run unless ``start_mode`` is time). An odometry
message with a bad field (``ros/safety.py``) is ignored; once the run started
(not lockstep) the odometry changes nothing, so the node drops its ``odom``
subscription at its next tick (``ros2 node info`` then lists none); a
reference that would carry a non-finite value is not published. The streamed
points are published serialized (``wire.cdr.reference_cdr``), and neither
built nor published while ``reference`` has no subscriber (unless its
durability is overridden: a volatile topic would deliver them to no one).

The decisions (start, which reference holds, lockstep snapping, the end) are
:class:`~smc_tracker.ros.reference_loop.ReferenceScheduler`'s (no rclpy);
this node converts what it returns into messages and publishes them.
"""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import HistoryPolicy
from rclpy.serialization import deserialize_message, serialize_message
from smc_tracker import interface as ifc
from smc_tracker.core.references import Reference
from smc_tracker.ros import qos as rq
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.fastpath import now_ns, ReaderCheck
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager, StartupError
from smc_tracker.ros.reference_loop import Emit, scheduler_from_flat
from smc_tracker.wire import cdr, decode, encode, received
from std_msgs.msg import Bool
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['ReferencePublisher', 'main']

_NO_WAIT = Duration(seconds=0)   # wait_for_all_acked: look, do not wait


class ReferencePublisher(Node):
    """Streams the reference trajectory to the controller."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        super().__init__('reference_publisher', **kwargs)
        self.pm: ParameterManager[dict] = ParameterManager(self, 'reference_publisher', dict,
                                                           cli_args=kwargs.get('cli_args'))
        f = self.pm.flat
        try:
            self.sched = scheduler_from_flat(f)
        except ValueError as exc:
            msg = f'node reference_publisher: {exc}'
            raise StartupError(msg) from None
        self.traj = self.sched.traj
        self.duration = self.sched.duration
        self.dt: float = f['dt']
        self.lockstep: bool = f['lockstep']
        self.outbox: list[bytes] = []   # serialized reference points
        self.backlog = False   # lockstep: a backlog is going out burst by burst
        latched = ifc.QOS_LATCHED
        # reliable, depth 10; lockstep answers every odometry message as fast as the loop
        # runs: a deeper history keeps every point for a slower reader (the recorder)
        deep = ifc.qos_stream(self.lockstep)
        with declaring(self.pm):   # the qos_overrides.* parameters
            self.ref_pub = rq.create_publisher(self, MultiDOFJointTrajectory, ifc.REFERENCE,
                                               deep)
            self.ref_readers = ReaderCheck(self.ref_pub)
            self.path_pub = rq.create_publisher(self, Path, ifc.REFERENCE_PATH, latched)
            self.fin_pub = rq.create_publisher(self, Bool, ifc.REFERENCE_FINISHED, latched)
            self.traj_pub = rq.create_publisher(self, MultiDOFJointTrajectory, ifc.TRAJECTORY,
                                                latched)
            # raw: only its bytes are read (wire.received.odom_from_cdr); after the start (not
            # lockstep) an odometry changes nothing here and the subscription goes (_tick),
            # so it has no QoS event handler (rq.create_subscription, events): an odometry of
            # an incompatible QoS is reported by the controller, which reads the same topic
            self.odom_sub: Any = rq.create_subscription(self, Odometry, ifc.ODOM,
                                                        self._on_odom, deep, raw=True,
                                                        events=False)
            # the start the controller tracks this trajectory from: the one every form follows
            self.active_sub = rq.create_subscription(self, MultiDOFJointTrajectory,
                                                     ifc.ACTIVE_TRAJECTORY, self._on_active,
                                                     latched, raw=True)
        rq.unused_overrides(self)
        self.fin_pub.publish(Bool(data=False))
        try:   # a trajectory that cannot be sampled is a start-up error
            sampled = self.sched.sampled()
            # serialized once, here: sending it at the start only writes the start stamp
            self.wire: bytes = serialize_message(encode.trajectory_to_msg(
                sampled, 0, f['frame_id'], f['child_frame_id']))
        except ValueError as exc:
            text = f'node reference_publisher: trajectory not published: {exc}'
            raise StartupError(text) from None
        self._publish_path()
        self._send(self.sched.begin())
        if self.lockstep:
            self.timer = self.create_timer(0.02, self._flush,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.timer = self.create_timer(self.dt, self._tick)
        self.get_logger().info(f'reference_publisher: {f["trajectory"]}, {self.duration} s, '
                               f'dt={self.dt} s, start {f["start_mode"]}, '
                               f'lockstep={self.lockstep}')

    @property
    def finished(self) -> bool:
        """Say whether the run's duration is over (``reference_finished`` true)."""
        return self.sched.finished

    @property
    def waits_for_odometry(self) -> bool:
        """Say whether the trajectory waits for the robot: its start is the first odometry."""
        return self.sched.waits_for_odometry()

    def _publish_path(self) -> None:
        start = self.sched.start_ns
        self.path_pub.publish(encode.path_msg(self.sched.path(), start or 0,
                                              self.pm.flat['frame_id']))

    def _publish_trajectory(self) -> None:
        sampled, start = self.sched.trajectory()
        self.traj_pub.publish(cdr.with_header_stamp_cdr(self.wire, start))
        self.get_logger().info(f'trajectory published: {len(sampled.points)} points, '
                               f'{sampled.duration:.3f} s, start '
                               f'{"on the controller" if start == 0 else f"at {start} ns"}')

    def _on_active(self, raw: bytes) -> None:
        """
        Follow the start the controller announces for this publisher's trajectory.

        The controller republishes a received trajectory's own bytes with its
        start: the same bytes after the stamp are this trajectory (no
        deserialization, whatever its size); other bytes are compared point by
        point (a controller that built its own message).
        """
        now = now_ns(self.get_clock())
        stamp = cdr.odom_stamp_cdr(raw)
        if stamp is not None and raw[12:] == self.wire[12:]:
            self._send(self.sched.on_announced(stamp, True, now))
            return
        try:
            start, _, traj = decode.msg_to_trajectory(
                deserialize_message(raw, MultiDOFJointTrajectory))
        except ValueError as exc:
            self.get_logger().warning(f'active_trajectory ignored: {exc}')
            return
        self._send(self.sched.on_announced(start, self.sched.is_ours(traj), now))

    def reference_at(self, t: float) -> Reference:
        """Return the reference at run time ``t`` [s]; after ``duration``: final pose, at rest."""
        return self.sched.reference_at(t)

    def _drain_log(self) -> None:
        if not self.sched.log:   # the usual step: nothing to log
            return
        log = self.get_logger()
        for level, text in self.sched.log:
            if level == 'error':   # the one error: a point not published, throttled
                log.error(text, throttle_duration_sec=1.0)
            else:
                log.info(text)
        self.sched.log.clear()

    def _send(self, out: Emit) -> None:
        f = self.pm.flat
        if out.trajectory:
            self._publish_trajectory()
        if out.path:
            self._publish_path()
        if out.unfinished:
            self.fin_pub.publish(Bool(data=False))
        for p in out.points:
            try:   # serialized: no message object, no rclpy conversion (the fleet's cost)
                msg = cdr.reference_cdr(p.ref, p.stamp, p.from_start, f['frame_id'],
                                        f['child_frame_id'])
            except ValueError as exc:   # checked by the scheduler; a safety net
                self.get_logger().error(f'reference not published: {exc}',
                                        throttle_duration_sec=1.0)
                continue
            self.outbox.append(msg)
        self._drain_log()
        if out.points:
            self._flush()
        if out.finished:
            self.fin_pub.publish(Bool(data=True))

    def _flush(self) -> None:
        if self.lockstep:
            if self.outbox and self.ref_pub.get_subscription_count() >= 1:
                self._publish_backlog()
            return
        if self.ref_readers():
            for msg in self.outbox:
                self.ref_pub.publish(msg)
        self.outbox.clear()

    def _publish_backlog(self) -> None:
        """
        Lockstep: publish the queued points in bursts the writer's history holds.

        Points answered before ``reference`` had a reader (the loop runs as soon
        as the robot's odometry readers have matched, the recorder's reader of
        this topic can match later) wait in the outbox. Published at once, a
        backlog longer than the history depth (KEEP_LAST) would overwrite its
        oldest points before the reader had them. So a backlog goes out half a
        history at a time, the next burst only once the readers acknowledged the
        last (reliable); nothing blocks: until then the
        points wait in the outbox and the 20 ms timer looks again. One step's
        point, the usual case, goes out at once.
        """
        qos = self.ref_pub.qos_profile
        # KEEP_ALL (a qos_overrides history) overwrites nothing: no bursts
        burst = (len(self.outbox) if qos.history == HistoryPolicy.KEEP_ALL
                 else max(1, qos.depth // 2))
        if self.backlog and not self.ref_pub.wait_for_all_acked(_NO_WAIT):
            return
        for msg in self.outbox[:burst]:
            self.ref_pub.publish(msg)
        del self.outbox[:burst]
        self.backlog = bool(self.outbox)

    def _on_odom(self, msg: bytes) -> None:
        if not self.sched.wants_odometry():
            return
        try:   # serialized (a raw subscription); a corrupt odometry neither starts nor steps
            stamp = received.odom_from_cdr(msg)[0]
        except ValueError as exc:
            self.get_logger().warning(f'odometry ignored: {exc}', throttle_duration_sec=1.0)
            return
        self._send(self.sched.on_odometry(stamp))

    def _tick(self) -> None:
        out = self.sched.tick(now_ns(self.get_clock()), point=self.ref_readers())
        if self.odom_sub is not None and not self.sched.wants_odometry() and not out.trajectory:
            # started (or a start that needs no odometry): an odometry message can change
            # nothing any more, so the subscription goes; each message would cost its
            # delivery and a callback (a tenth of a fleet robot's step). Here, not in
            # _on_odom: a subscription is not destroyed inside its own callback
            self.destroy_subscription(self.odom_sub)
            self.odom_sub = None
        self._send(out)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``reference_publisher``."""
    raise SystemExit(run_node(ReferencePublisher, 'reference_publisher', args))


if __name__ == '__main__':
    main()
