"""
How the controller takes a trajectory or a plan: from its bytes, off the control thread if large.

The ``trajectory`` and ``plan`` subscriptions are raw: the point (pose) count
is read from the first bytes and a message over ``max_trajectory_points``
refused undeserialized (rclpy takes seconds for 200,000 points, while no
command, stop or status would go out). Each topic is read by a transient-local
and a volatile subscription, each message once (``ros/twin_inputs.py``). A
message of more than :data:`ASYNC_POINTS` points is deserialized and
converted by a :class:`Worker` thread outside lockstep and taken by the
control thread at its next step; in lockstep it is taken at once, so the step
it starts on does not depend on the machine. A one-point trajectory is an
untimed go-to, timed from the robot at ``goto_speed``; a plan is timed from
the robot's pose and speed (:mod:`smc_tracker.core.path_timing`).
"""

from __future__ import annotations

from collections import deque
import queue
import threading
import time
from typing import Any, Callable

from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message
from smc_tracker import interface as ifc
from smc_tracker.core.path_timing import PlanLimits, time_goto, time_plan
from smc_tracker.core.trajectory import TrajectoryError
from smc_tracker.ros import qos as rq
from smc_tracker.ros.twin_inputs import sampled_digest, TwinFilter
from smc_tracker.wire import cdr, decode
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['ASYNC_POINTS', 'TrajectoryIntake', 'Worker']

ASYNC_POINTS = 1000   # a trajectory or plan of more points is converted off the control thread
_HEAD_BYTES = 65536   # [bytes] read for a point or pose count (header, frame, joint names)
Twin = tuple[TwinFilter, str, float]   # twin filter, side, arrival [s] monotonic
Raw = bytes | memoryview   # a serialized message (a view: rcl's buffer, ros/raw_take.py)
Converted = tuple[str, Any, str]   # (source, (start, frame, trajectory) or None, error text)


class Worker:
    """One daemon thread that runs the queued jobs in order (started with the first)."""

    def __init__(self, name: str = 'trajectory_worker') -> None:
        """Make the queue; the thread starts at the first :meth:`put`."""
        self.name = name
        self.jobs: queue.Queue[Callable[[], None]] = queue.Queue()
        self.thread: threading.Thread | None = None

    def put(self, job: Callable[[], None]) -> None:
        """Queue ``job`` for the thread."""
        if self.thread is None:
            self.thread = threading.Thread(target=self._run, name=self.name, daemon=True)
            self.thread.start()
        self.jobs.put(job)

    def _run(self) -> None:
        while True:
            job = self.jobs.get()
            job()
            self.jobs.task_done()


class TrajectoryIntake:
    """The controller node's trajectory and plan input (``node``: its :class:`SmcController`)."""

    def __init__(self, node: Any, worker: Worker,
                 keep_wire: Callable[[Any, bytes], None]) -> None:
        """Take inputs for ``node``; ``keep_wire(traj, bytes)`` keeps a trajectory's bytes."""
        self.node = node
        self.worker = worker
        self.keep_wire = keep_wire
        self.ready: deque[Converted] = deque()   # converted by the worker, not yet taken
        self.subs: list[Any] = []                # the raw subscriptions

    def twin_subscriptions(self, msg_type: Any, topic: str, source: str,
                           host: Any = None) -> None:
        """
        Read ``topic`` with a transient-local and a volatile subscription, each message once.

        Both hand the serialized message to the node's ``_on_raw`` (the size
        checked first, the copy on the other subscription dropped by a
        :class:`TwinFilter`). The volatile one has the entity id ``volatile``
        (its overrides: ``qos_overrides.<topic>.subscription_volatile.*``).
        ``host``: an :class:`~smc_tracker.ros.intake_participant.Intake` to
        make them on (its participant), else the node.
        """
        twins = TwinFilter()
        node = self.node

        def make(side: str) -> Callable[[Raw], None]:
            def take(data: Raw) -> None:
                node._on_raw(source, data, (twins, side, time.monotonic()))
            return take
        if host is not None:   # an Intake (ros/intake_participant.py): its participant
            self.subs += [
                host.subscribe(node, msg_type, topic, make('latched'), ifc.QOS_LATCHED,
                               tolerated=('DURABILITY',)),
                host.subscribe(node, msg_type, topic, make('volatile'), ifc.QosSpec(1),
                               entity_id='volatile')]
            return
        self.subs += [
            rq.create_subscription(node, msg_type, topic, make('latched'), ifc.QOS_LATCHED,
                                   raw=True, tolerated=('DURABILITY',)),
            rq.create_subscription(node, msg_type, topic, make('volatile'), ifc.QosSpec(1),
                                   entity_id='volatile', raw=True)]

    def too_large(self, source: str, count: int | None, what: str) -> bool:
        """Refuse (status, one log line) a serialized message of more than the point limit."""
        limit = self.node.pm.flat['max_trajectory_points']
        if count is None or count <= limit:
            return False
        self.node.loop.trajectory_error(
            source, f'{source} has {count} {what}, more than max_trajectory_points = {limit}')
        self.node._drain_log()
        return True

    def on_raw(self, source: str, raw: Raw, twin: Twin | None) -> None:
        """
        Take a serialized trajectory or plan: refuse it from its size, or receive it.

        ``twin``: (filter, side, arrival [s] monotonic) of a twin subscription.
        Nothing here reads the whole message on this thread but a small one: a
        refused message is known to the twin filter by its length and ends
        (``sampled_digest``), a large one by the digest of all its bytes,
        computed by the worker thread (some 75 ms for 37 MB).
        """
        # the count from the first bytes (a view of rcl's buffer is not copied whole here;
        # None when they do not hold it: converted by the worker, which deserializes all)
        head = raw if isinstance(raw, bytes) else bytes(raw[:_HEAD_BYTES])
        if source == 'trajectory':
            count, what = cdr.trajectory_points_cdr(head), 'points'
        else:
            count, what = cdr.path_poses_cdr(head), 'poses'
        if count is not None and count > self.node.pm.flat['max_trajectory_points']:
            if twin is None or twin[0].accept(twin[1], raw, twin[2], sampled_digest(raw)):
                self.too_large(source, count, what)
            return
        self.receive(source, raw, count, twin)

    def receive(self, source: str, raw: Raw, count: int | None,
                twin: Twin | None = None) -> None:
        """
        Deserialize and convert a trajectory or plan: here, or off the control thread.

        A message of more than ``ASYNC_POINTS`` points (or of unknown count)
        outside lockstep goes to the worker thread, so the commands, stops
        and statuses go on while its digest is computed (``twin``) and rclpy
        deserializes it (both let the other threads run); the result is
        taken by the control thread at its next step (:meth:`take_ready`).
        """
        if self.node.lockstep or (count is not None and count <= ASYNC_POINTS):
            if twin is None or twin[0].accept(twin[1], raw, twin[2]):
                self.apply(self.convert(source, raw))
            return
        self.worker.put(lambda: self._convert_later(source, raw, twin))

    def _convert_later(self, source: str, raw: Raw, twin: Twin | None) -> None:
        """Worker thread: convert a message (unless the twin filter drops it) into ``ready``."""
        if twin is None or twin[0].accept(twin[1], raw, twin[2]):
            self.ready.append(self.convert(source, raw))

    def convert(self, source: str, raw: Raw) -> Converted:
        """
        Return (source, (start, frame, trajectory) or None, error text) of a serialized message.

        Touches nothing the control thread writes (it reads the latest
        odometry for a plan's or a go-to's start).
        """
        msg_type = MultiDOFJointTrajectory if source == 'trajectory' else Path
        try:
            msg = deserialize_message(raw if isinstance(raw, bytes) else bytes(raw), msg_type)
        except MemoryError:
            return source, None, f'{source} of {len(raw)} bytes does not fit in memory'
        except Exception as exc:  # noqa: BLE001 (any failure of the C conversion)
            return source, None, f'{source} does not deserialize: {exc}'
        try:
            got = self.trajectory_of(msg) if source == 'trajectory' else self.plan_of(msg)
            if source == 'trajectory' and len(msg.points) > 1:   # not a go-to: as received
                self.keep_wire(got[2], bytes(raw))   # a view of a reused buffer: copied
            return source, got, ''
        except ValueError as exc:
            return source, None, str(exc)
        except MemoryError:   # linear in the points, but max_trajectory_points may be large
            del msg
            return source, None, f'{source} of {len(raw)} bytes does not fit in memory'

    def apply(self, result: Converted) -> None:
        """Take a converted trajectory or plan (control thread), or refuse it with its reason."""
        node = self.node
        source, got, error = result
        if got is None:
            node.loop.trajectory_error(source, error)
        else:
            start, frame, traj = got
            node.loop.on_trajectory(start, frame, traj, source)
            if node.lockstep and source == 'trajectory':
                node._emit(node.loop.lockstep_steps(time.monotonic()))
        node._drain_log()

    def take_ready(self) -> None:
        """Take what the worker thread has converted (called by the control thread)."""
        while self.ready:
            self.apply(self.ready.popleft())

    def on_message(self, source: str, msg: Any) -> None:
        """Take a deserialized trajectory or plan message, on this thread."""
        try:
            got = self.trajectory_of(msg) if source == 'trajectory' else self.plan_of(msg)
        except ValueError as exc:
            self.apply((source, None, str(exc)))
        else:
            self.apply((source, got, ''))

    def plan_limits(self, v_max: float | None = None) -> PlanLimits:
        """Return the ``plan.*`` limits (``v_max`` in place of ``plan.v_max`` if given)."""
        f = self.node.pm.flat
        return PlanLimits(v_max=f['plan.v_max'] if v_max is None else v_max,
                          a_max=f['plan.a_max'], lateral_a_max=f['plan.lateral_a_max'],
                          w_max=f['plan.w_max'], spacing=f['plan.spacing'],
                          smoothing=f['plan.smoothing'], join_distance=f['plan.join_distance'])

    def trajectory_of(self, msg: MultiDOFJointTrajectory) -> tuple[int, str, Any]:
        """Return (start [ns], frame, trajectory) of a message; ValueError naming the problem."""
        flat = self.node.pm.flat
        start, frame, traj = decode.msg_to_trajectory(msg, flat['max_trajectory_points'])
        if len(traj.points) == 1:
            # an untimed go-to: timed from the robot at goto_speed, starting now
            odom = self.node.loop.odom
            if odom is None:
                text = ('a one-point trajectory (an untimed go-to) needs odometry of the '
                        'robot first')
                raise TrajectoryError(text)
            goal = traj.points[0]
            traj = time_goto(odom[1], (goal.x, goal.y, goal.theta),
                             self.plan_limits(flat['goto_speed']))
            start = 0
        return start, frame, traj

    def plan_of(self, msg: Path) -> tuple[int, str, Any]:
        """Return (0 = the next step, frame, timed plan) of a Path; ValueError naming it."""
        f = self.node.pm.flat
        _stamp, frame, poses = decode.path_to_poses(msg)   # its stamp is when it was planned
        if len(poses) > f['max_trajectory_points']:
            text = (f'plan has {len(poses)} poses, more than max_trajectory_points = '
                    f'{f["max_trajectory_points"]}')
            raise TrajectoryError(text)
        odom = self.node.loop.odom
        traj = time_plan(poses, self.plan_limits(), odom[1] if odom is not None else None,
                         f['max_trajectory_points'])
        return 0, frame, traj
