"""
SMC controller node (``smc_controller``): a thin adapter around ``ros/controller_loop.py``.

Inputs: ``odom`` (nav_msgs/Odometry) and, with ``reference_input:
trajectory`` (the default), ``trajectory`` (trajectory_msgs/MultiDOFJointTrajectory,
a whole trajectory, transient local) and ``plan`` (nav_msgs/Path, poses
without timing: time-parameterised here by :mod:`smc_tracker.core.path_timing`
from the robot's current pose and speed); with ``reference_input: points``
the streamed one-point ``reference`` messages, interpolated by stamp. On the
arrival of each odometry message (``trigger: odom``, the default) or at a
fixed rate (``trigger: timer``) it samples the reference at the odometry
stamp, runs :func:`smc_tracker.core.controllers.control` and publishes
``wheel_torques`` or ``cmd_vel`` (the measured speed plus the accelerations
over the measured odometry period, within ``limits.*``; zero while the robot
is held at rest) plus ``controller_state`` every step (not published while it has no
subscriber, unless its durability is overridden: a volatile topic would
deliver it to no one). The torque commands and ``controller_state`` go out
serialized (``wire.cdr.torques_cdr``, ``controller_state_cdr``), the
odometry is read from its bytes (``wire.received.odom_from_cdr``). The ``trajectory`` and
``plan`` subscriptions are raw too: the point count is read from the bytes and a message
over ``max_trajectory_points`` refused undeserialized; one of more than ``_ASYNC_POINTS``
points is deserialized and converted by a worker thread outside lockstep and taken by the
control thread at its next step. A one-point trajectory is an untimed go-to, timed from
the robot at ``goto_speed`` (``path_timing.time_goto``). Every trajectory it starts
tracking is republished, with its resolved start stamp, on
``active_trajectory`` (transient local) for RViz and bags.

With ``lockstep`` it computes exactly once per odometry stamp, the
trajectory time snapped to k dt, so that the lockstep run equals the offline
simulation. Fail-safe behaviour (``docs/faults.md``): bad messages are
rejected and counted, stale inputs and clock jumps command a stop, a bad
trajectory or plan is refused with an error naming the point and field (no
motion if there is no other), and on SIGINT / SIGTERM it publishes a final stop.

Quiet when idle: no command is published before the controller tracks (it
says so in ``controller_state``, status 1, and in the log). A stop publishes
the zero command ``stop_repeats`` times (one per status period), then the
command topic stays silent until tracking resumes, so a teleop or navigation
stack sharing the topic is not fought. Every endpoint is made through
:mod:`smc_tracker.ros.qos` (``qos_overrides.*`` parameters), and
``/diagnostics`` carries the loop's health every ``diagnostics_period``.
"""

from __future__ import annotations

from collections import deque
import math
import queue
import threading
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from smc_tracker import interface as ifc
from smc_tracker.core.controllers import Command, ControllerParams, traction_warning
from smc_tracker.core.path_timing import PlanLimits, time_goto, time_plan
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import TrajectoryError
from smc_tracker.params import controller_params_from
from smc_tracker.ros import diagnostics as dg
from smc_tracker.ros import qos as rq
from smc_tracker.ros import raw_take
from smc_tracker.ros.controller_loop import ActiveTrajectory, ControllerLoop, LoopConfig, Step
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.fastpath import now_ns, ReaderCheck
from smc_tracker.ros.goal_checker import GoalChecker, GoalTolerances
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager
from smc_tracker.ros.progress_checker import ProgressChecker
from smc_tracker.ros.speed_limit import peak_speed, TimeWarp
from smc_tracker.ros.tracking_feedback import Feedback, frame_errors, Remaining
from smc_tracker.ros.twin_inputs import sampled_digest, TwinFilter
from smc_tracker.wire import cdr, decode, encode, outgoing, received
from std_msgs.msg import Bool, Float64, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['SmcController', 'main']

STATUS_TRACKING = ifc.STATUS_TRACKING
_WAIT_PERIOD = 0.05  # [s] wall: status period while the control timer does not run
_SLOW_ODOM = 2.0     # a measured odometry period beyond this many dt is warned about (once)
_ASYNC_POINTS = 1000  # a trajectory or plan of more points is converted off the control thread
_WIRES_KEPT = 4       # serialized trajectories kept for their announcements on active_trajectory
_Twin = tuple[TwinFilter, str, float]   # twin filter, side, arrival [s] monotonic
_Raw = bytes | memoryview   # a serialized message (a view: rcl's buffer, ros/raw_take.py)
_HEAD_BYTES = 65536   # [bytes] read for a point or pose count (header, frame, joint names)


class SmcController(Node):
    """Approach-angle SMC (or a baseline) closing the loop over topics."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        super().__init__('smc_controller', **kwargs)
        self.pm: ParameterManager[ControllerParams] = ParameterManager(
            self, 'smc_controller', controller_params_from, self._on_params,
            cli_args=kwargs.get('cli_args'))
        f = self.pm.flat
        self.dt: float = f['dt']                       # [s]
        self.lockstep: bool = f['lockstep']
        self.trigger: str = f['trigger']
        self.odom_triggered = self.trigger == 'odom' and not self.lockstep
        self.cmd_vel_mode = f['output_mode'] == 'cmd_vel'
        self.stamped = f['cmd_vel_type'] == 'stamped'
        self.joint_order = tuple(f['joint_order'])
        self.loop = ControllerLoop(self.pm.value, LoopConfig(
            dt=self.dt, lockstep=self.lockstep, cmd_vel_mode=self.cmd_vel_mode,
            reference_input=f['reference_input'], odom_timeout=f['odom_timeout'],
            reference_timeout=f['reference_timeout'],
            max_points=f['max_trajectory_points'], measured_period=f['measured_period'],
            stamp_tolerance=f['stamp_tolerance'], catch_up_margin=f['catch_up_margin'],
            follow_tolerance=f['follow_tolerance'], cmd_vel_window=f['cmd_vel_window']))
        self.loop.on_activate = self._on_activate
        # use_sim_time is fixed once running: a switch of clock would move every stamp
        # (the trajectory would restart from its start); refused before rclpy's TimeSource
        # acts on it (callbacks added later run first)
        self.add_on_set_parameters_callback(self._refuse_clock_switch)
        # goal and progress checks (ros/goal_checker.py, ros/progress_checker.py)
        self.goal = GoalChecker(self._goal_tolerances())
        self.progress = ProgressChecker(f['progress.radius'], f['progress.time'])
        self.remaining: Remaining | None = None   # of the trajectory tracked
        self.feedback: Feedback | None = None     # of the last tracking step
        self.tracked_traj: ActiveTrajectory | None = None   # the trajectory tracked
        self._wires: list[tuple[Any, bytes]] = []   # trajectories' serialized forms
        self.topic_speed_limit = 0.0                  # [m/s] from the speed_limit topic
        self.outbox: list[tuple[Any, Any, bool]] = []   # (cmd, state, stop): messages or bytes
        self.stop_repeats: int = f['stop_repeats']
        self.stops_sent = self.stop_repeats   # idle: no command until it tracks
        self.commands_sent = 0
        self.tracked = False            # a tracking command was ever sent
        self.tracking_since_stop = False
        self.last_command: Any = None
        self.readers_ready = False   # lockstep: the per-step topics' readers have matched
        self.odom_slow = False       # the odometry period was last found beyond _SLOW_ODOM dt
        # large trajectories and plans: converted by a worker thread, taken by the control one
        # (source, serialized message, twin) or ('active', (trajectory, start, frame), None)
        self._jobs: queue.Queue[tuple[str, Any, _Twin | None]] = queue.Queue()
        self._raw_subs: list[Any] = []        # trajectory and plan (raw)
        self.raw_taker: raw_take.RawTaker | None = None
        self._ready: deque[tuple[str, Any, str]] = deque()
        self._worker: threading.Thread | None = None
        self.last_tick_wall = -1e9                      # [s] monotonic, last control tick
        self.last_wait_state = 0.0                      # [s] monotonic
        self.last_wait_status = STATUS_TRACKING         # status the watchdog last published
        rel, latched = ifc.QOS_INPUT, ifc.QOS_LATCHED
        # lockstep runs as fast as the robot and the controller answer each other: a deeper
        # history keeps every message for a slower reader (the recorder)
        out = ifc.qos_stream(self.lockstep)
        with declaring(self.pm):   # the qos_overrides.* parameters
            if self.cmd_vel_mode:
                self.cmd_pub = rq.create_publisher(self, TwistStamped if self.stamped else Twist,
                                                   ifc.CMD_VEL, out)
            else:
                self.cmd_pub = rq.create_publisher(self, Float64MultiArray, ifc.WHEEL_TORQUES,
                                                   out)
            self.state_pub = rq.create_publisher(self, Float64MultiArray, ifc.CONTROLLER_STATE,
                                                 out)
            self.state_readers = ReaderCheck(self.state_pub)
            self.active_pub = rq.create_publisher(self, MultiDOFJointTrajectory,
                                                  ifc.ACTIVE_TRAJECTORY, latched)
            self.goal_pub = rq.create_publisher(self, Bool, ifc.GOAL_REACHED, latched)
            # raw: the odometry is read from its bytes (wire.received.odom_from_cdr), not
            # converted to a Python message first (about 150 us a message in a fleet)
            rq.create_subscription(self, Odometry, ifc.ODOM, self._on_odom, rel, raw=True)
            if f['reference_input'] == 'points':
                rq.create_subscription(self, MultiDOFJointTrajectory, ifc.REFERENCE,
                                       self._on_reference, rel)
                rq.create_subscription(self, Bool, ifc.REFERENCE_FINISHED, self._on_finished,
                                       latched)
            else:
                # raw: the point / pose count is read from the bytes and a message over
                # max_trajectory_points refused before rclpy deserializes it (seconds for
                # 200,000 points, while no command, stop or status would go out); latched
                # and volatile publishers alike (ros/twin_inputs.py)
                self._twin_subscriptions(MultiDOFJointTrajectory, ifc.TRAJECTORY, 'trajectory')
                self._twin_subscriptions(Path, ifc.PLAN, 'plan')
                # taken by a thread of their own, rcl's take with the interpreter lock
                # released (ros/raw_take.py): rclpy's holds it (0.1 to 0.2 s for 37 MB, in
                # which no step runs); lockstep keeps the executor's take (its order)
                if not self.lockstep and raw_take.available():
                    self.raw_taker = raw_take.RawTaker(self, self._raw_subs)
            if f['reference_input'] != 'points':
                rq.create_subscription(self, Float64, ifc.SPEED_LIMIT, self._on_speed_limit,
                                       rel)
            self.diag_pub: Any = None
            if f['diagnostics_period'] > 0.0:
                self.diag_pub = rq.create_publisher(self, DiagnosticArray, ifc.DIAGNOSTICS,
                                                    ifc.QOS_DIAGNOSTICS)
        # diagnostics: the rate held, the share of saturated steps, the last tracking error
        self.rate_meter = dg.RateMeter(1.0)
        self.saturated: deque[bool] = deque(maxlen=100)   # the last 100 steps
        self.last_error: float | None = None
        if self.diag_pub is not None:
            self.diag_timer = self.create_timer(f['diagnostics_period'], self.publish_diagnostics,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer: Any = None
        if self.lockstep:
            self.timer = self.create_timer(0.02, self._flush, clock=steady)
        elif self.odom_triggered:
            # steps run in _on_odom; the watchdog covers odometry that stopped coming
            self.watchdog = self.create_timer(max(self.dt, _WAIT_PERIOD / 2), self._watchdog,
                                              clock=steady)
        else:
            self.timer = self.create_timer(self.dt, self._tick)
            # a frozen node clock (sim time without /clock) must not hide dead inputs
            self.watchdog = self.create_timer(max(self.dt, 0.01), self._watchdog, clock=steady)
        p = self.pm.value
        self.get_logger().info(
            f'smc_controller: {p.controller}/{p.law}, dt={self.dt} s, output '
            f'{ifc.CMD_VEL if self.cmd_vel_mode else ifc.WHEEL_TORQUES}, '
            f'lockstep={self.lockstep}, '
            f'trigger={self.trigger}, reference_input={f["reference_input"]}, '
            f'odom_timeout={f["odom_timeout"]} s, reference_timeout={f["reference_timeout"]} s')
        traction = traction_warning(p.limits, p.robot)
        if traction:
            self.get_logger().warning(traction)
        self.get_logger().info(
            f'idle: no command on {self.cmd_pub.topic_name} until odometry and a '
            f'{f["reference_input"]} arrive; a stop sends {self.stop_repeats} zero commands')
        rq.unused_overrides(self)

    # compatibility with the previous node's attributes (tests, benches) ---------------------
    @property
    def steps(self) -> int:
        """Control steps computed so far."""
        return self.loop.steps

    @property
    def rejected(self) -> int:
        """Input messages rejected so far."""
        return self.loop.rejected

    def _on_params(self, prm: ControllerParams) -> None:
        if hasattr(self, 'loop'):
            self.loop.set_params(prm)   # the change is logged once (ParameterManager)
            self.goal.tol = self._goal_tolerances()
            self.progress.radius = self.pm.flat['progress.radius']
            self.progress.time = self.pm.flat['progress.time']
            self._apply_speed_limit()

    def _goal_tolerances(self) -> GoalTolerances:
        f = self.pm.flat
        return GoalTolerances(f['goal.xy_tolerance'], f['goal.yaw_tolerance'],
                              f['goal.stateful'], f['goal.stopped_v'], f['goal.stopped_w'])

    def _refuse_clock_switch(self, params: list[Any]) -> SetParametersResult:
        """Refuse a run-time change of ``use_sim_time`` (naming the value)."""
        for p in params:
            if p.name != 'use_sim_time':
                continue
            current = self.get_parameter('use_sim_time').value
            if p.value != current:
                return SetParametersResult(
                    successful=False,
                    reason=f'use_sim_time = {p.value!r} refused: it is fixed at start-up '
                           f'(now {current!r}; a switch of clock would move the trajectory '
                           'timing); restart the node with -p use_sim_time:=<value>')
        return SetParametersResult(successful=True)

    def _drain_log(self) -> None:
        if not self.loop.log:   # the usual step: nothing to log
            return
        log = self.get_logger()
        for level, text in self.loop.log:
            if level == 'error':
                log.error(text)
            elif level == 'warning':
                log.warning(text)
            else:
                log.info(text)
        self.loop.log.clear()

    # inputs -----------------------------------------------------------------------------
    def _on_odom(self, msg: bytes) -> None:
        if self.raw_taker is not None and self.raw_taker.pending:
            self.raw_taker.deliver()   # trajectories and plans taken by its thread
        if self._ready:
            self._apply_ready()
        wall = time.monotonic()
        now = now_ns(self.get_clock())
        try:   # a raw subscription: the serialized message
            stamp, state, frame = received.odom_from_cdr(msg)
        except ValueError as exc:
            self.loop.reject('odom', str(exc))
            if self.odom_triggered:
                self._tick()  # the stop for a rejected input, now
            self._drain_log()
            return
        if self.loop.answered(stamp):
            # the robot resent: answer again (unless the answer waits for its readers)
            if (stamp == self.loop.last_answered and self.last_command is not None
                    and not self.outbox):
                self.cmd_pub.publish(self.last_command)
            return
        ok = self.loop.on_odometry(stamp, state, frame, wall, now)
        if ok:
            self._check_odom_period()
        if not ok:
            if self.odom_triggered:
                self._tick()
        elif self.lockstep:
            self._emit(self.loop.lockstep_steps(wall))
        elif self.odom_triggered:
            self._tick()
        self._drain_log()

    def _check_odom_period(self) -> None:
        """
        Warn once when the odometry comes much slower than ``dt`` (median of the last periods).

        The law's period follows the measured odometry period only up to
        10 dt (``ControllerLoop.period``); a slower robot gets commands built
        for a shorter period than they last. One warning when the median goes
        beyond ``_SLOW_ODOM`` dt, another only after it came back below.
        """
        periods = self.loop.periods
        if self.lockstep or len(periods) < (periods.maxlen or 0):
            return
        med = sorted(periods)[len(periods) // 2] / ifc.NS   # [s]
        slow = med > _SLOW_ODOM * self.dt
        if slow and not self.odom_slow:
            self.loop.log.append((
                'warning', f'odometry period {med:.3g} s (median of the last {len(periods)}) '
                           f'is more than {_SLOW_ODOM:g} x dt = {_SLOW_ODOM * self.dt:g} s: '
                           f'the law integrates over at most {min(10.0 * self.dt, 1.0):g} s; '
                           f'set dt near the odometry period'))
        self.odom_slow = slow

    def _twin_subscriptions(self, msg_type: Any, topic: str, source: str) -> None:
        """
        Read ``topic`` with a transient-local and a volatile subscription, each message once.

        Both take the serialized message to :meth:`_on_raw` (the size checked
        first, the copy on the other subscription dropped by a
        :class:`TwinFilter`). The volatile one has the entity id ``volatile``
        (its overrides: ``qos_overrides.<topic>.subscription_volatile.*``).
        """
        twins = TwinFilter()

        def make(side: str) -> Callable[[_Raw], None]:
            def take(data: _Raw) -> None:
                self._on_raw(source, data, (twins, side, time.monotonic()))
            return take
        self._raw_subs += [
            rq.create_subscription(self, msg_type, topic, make('latched'), ifc.QOS_LATCHED,
                                   raw=True, tolerated=('DURABILITY',)),
            rq.create_subscription(self, msg_type, topic, make('volatile'), ifc.QosSpec(1),
                                   entity_id='volatile', raw=True)]

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = decode.msg_to_reference(msg)
        except ValueError as exc:
            self.loop.reject('reference', str(exc))
            self._drain_log()
            return
        self.loop.on_reference_point(stamp, ref, time.monotonic())
        if self.lockstep:
            self._emit(self.loop.lockstep_steps(time.monotonic()))
        self._drain_log()

    def _on_finished(self, msg: Bool) -> None:
        self.loop.on_finished(bool(msg.data))
        self._drain_log()

    def _too_large(self, source: str, count: int | None, what: str) -> bool:
        """Refuse (status, one log line) a serialized message of more than the point limit."""
        limit = self.pm.flat['max_trajectory_points']
        if count is None or count <= limit:
            return False
        self.loop.trajectory_error(
            source, f'{source} has {count} {what}, more than max_trajectory_points = {limit}')
        self._drain_log()
        return True

    def _on_trajectory_raw(self, raw: bytes) -> None:
        """Take a serialized trajectory (no twin filter: one subscription)."""
        self._on_raw('trajectory', raw, None)

    def _on_plan_raw(self, raw: bytes) -> None:
        """Take a serialized plan (no twin filter: one subscription)."""
        self._on_raw('plan', raw, None)

    def _on_raw(self, source: str, raw: _Raw, twin: _Twin | None) -> None:
        """
        Take a serialized trajectory or plan: refuse it from its size, or receive it.

        ``twin``: (filter, side, arrival [s] monotonic) of a twin subscription
        (ros/twin_inputs.py). Nothing here reads the whole message on this
        thread but a small one: a refused message is known to the twin filter
        by its length and ends (``sampled_digest``), a large one by the digest
        of all its bytes, computed by the worker thread (some 75 ms for 37 MB).
        """
        # the count from the first bytes (a view of rcl's buffer is not copied whole here;
        # None when they do not hold it: converted by the worker, which deserializes all)
        head = raw if isinstance(raw, bytes) else bytes(raw[:_HEAD_BYTES])
        if source == 'trajectory':
            count, what = cdr.trajectory_points_cdr(head), 'points'
        else:
            count, what = cdr.path_poses_cdr(head), 'poses'
        if count is not None and count > self.pm.flat['max_trajectory_points']:
            if twin is None or twin[0].accept(twin[1], raw, twin[2], sampled_digest(raw)):
                self._too_large(source, count, what)
            return
        self._receive(source, raw, count, twin)

    def _receive(self, source: str, raw: _Raw, count: int | None,
                 twin: _Twin | None = None) -> None:
        """
        Deserialize and convert a trajectory or plan: here, or off the control thread.

        A message of more than ``_ASYNC_POINTS`` points (or of unknown count)
        outside lockstep goes to the worker thread, so the commands, stops
        and statuses go on while its digest is computed (``twin``) and rclpy
        deserializes it (both let the other threads run); the result is
        taken by the control thread at its next step (:meth:`_apply_ready`).
        In lockstep it is taken at once, so the step it starts on does not
        depend on the machine.
        """
        if self.lockstep or (count is not None and count <= _ASYNC_POINTS):
            if twin is None or twin[0].accept(twin[1], raw, twin[2]):
                self._apply(self._convert(source, raw))
            return
        self._start_worker()
        self._jobs.put((source, raw, twin))

    def _start_worker(self) -> None:
        if self._worker is None:
            self._worker = threading.Thread(target=self._work, name='trajectory_worker',
                                            daemon=True)
            self._worker.start()

    def _work(self) -> None:
        """Worker thread: convert the queued messages, in order, into ``_ready``; publish."""
        while True:
            source, raw, twin = self._jobs.get()
            if source == 'active':   # the trajectory to publish on active_trajectory
                self._publish_active(raw)
            elif twin is None or twin[0].accept(twin[1], raw, twin[2]):
                self._ready.append(self._convert(source, raw))
            self._jobs.task_done()

    def _convert(self, source: str, raw: _Raw) -> tuple[str, Any, str]:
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
            got = self._trajectory_of(msg) if source == 'trajectory' else self._plan_of(msg)
            if source == 'trajectory' and len(msg.points) > 1:   # not a go-to: as received
                self._keep_wire(got[2], bytes(raw))   # a view of a reused buffer: copied
            return source, got, ''
        except ValueError as exc:
            return source, None, str(exc)
        except MemoryError:   # linear in the points, but max_trajectory_points may be large
            del msg
            return source, None, f'{source} of {len(raw)} bytes does not fit in memory'

    def _apply(self, result: tuple[str, Any, str]) -> None:
        """Take a converted trajectory or plan (control thread), or refuse it with its reason."""
        source, got, error = result
        if got is None:
            self.loop.trajectory_error(source, error)
        else:
            start, frame, traj = got
            self.loop.on_trajectory(start, frame, traj, source)
            if self.lockstep and source == 'trajectory':
                self._emit(self.loop.lockstep_steps(time.monotonic()))
        self._drain_log()

    def _apply_ready(self) -> None:
        """Take what the worker thread has converted (called by the control thread)."""
        while self._ready:
            self._apply(self._ready.popleft())

    def _plan_limits(self, v_max: float | None = None) -> PlanLimits:
        f = self.pm.flat
        return PlanLimits(v_max=f['plan.v_max'] if v_max is None else v_max,
                          a_max=f['plan.a_max'], lateral_a_max=f['plan.lateral_a_max'],
                          w_max=f['plan.w_max'], spacing=f['plan.spacing'],
                          smoothing=f['plan.smoothing'], join_distance=f['plan.join_distance'])

    def _trajectory_of(self, msg: MultiDOFJointTrajectory) -> tuple[int, str, Any]:
        """Return (start [ns], frame, trajectory) of a message; ValueError naming the problem."""
        start, frame, traj = decode.msg_to_trajectory(msg, self.pm.flat['max_trajectory_points'])
        if len(traj.points) == 1:
            # an untimed go-to: timed from the robot at goto_speed, starting now
            odom = self.loop.odom
            if odom is None:
                text = ('a one-point trajectory (an untimed go-to) needs odometry of the '
                        'robot first')
                raise TrajectoryError(text)
            goal = traj.points[0]
            traj = time_goto(odom[1], (goal.x, goal.y, goal.theta),
                             self._plan_limits(self.pm.flat['goto_speed']))
            start = 0
        return start, frame, traj

    def _plan_of(self, msg: Path) -> tuple[int, str, Any]:
        """Return (0 = the next step, frame, timed plan) of a Path; ValueError naming it."""
        f = self.pm.flat
        _stamp, frame, poses = decode.path_to_poses(msg)   # its stamp is when it was planned
        if len(poses) > f['max_trajectory_points']:
            text = (f'plan has {len(poses)} poses, more than max_trajectory_points = '
                    f'{f["max_trajectory_points"]}')
            raise TrajectoryError(text)
        odom = self.loop.odom
        traj = time_plan(poses, self._plan_limits(), odom[1] if odom is not None else None,
                         f['max_trajectory_points'])
        return 0, frame, traj

    def _on_trajectory(self, msg: MultiDOFJointTrajectory) -> None:
        """Take a trajectory message (deserialized), on this thread."""
        try:
            got = self._trajectory_of(msg)
        except ValueError as exc:
            self._apply(('trajectory', None, str(exc)))
        else:
            self._apply(('trajectory', got, ''))

    def _on_plan(self, msg: Path) -> None:
        """Take a plan message (deserialized), on this thread."""
        try:
            got = self._plan_of(msg)
        except ValueError as exc:
            self._apply(('plan', None, str(exc)))
        else:
            self._apply(('plan', got, ''))

    def _on_speed_limit(self, msg: Float64) -> None:
        value = float(msg.data)
        if not math.isfinite(value):   # refused and counted; the limit in force stays
            self.loop.rejected += 1
            self.get_logger().warning(f'speed_limit refused: data = {value!r} is not finite '
                                      f'(the limit stays {self.loop.speed_limit:g} m/s)',
                                      throttle_duration_sec=1.0)
            return
        if value != self.topic_speed_limit:
            self.topic_speed_limit = value
            self._apply_speed_limit()

    def _apply_speed_limit(self, t: float | None = None) -> None:
        """
        Re-time the trajectory in force for the effective speed limit (ros/speed_limit.py).

        ``t`` [s]: the clock time from the trajectory's start at which the
        scale changes (None: the latest odometry's).
        """
        if not hasattr(self, 'topic_speed_limit'):
            return
        limits = [v for v in (self.pm.flat['speed_limit'], self.topic_speed_limit) if v > 0.0]
        limit = min(limits) if limits else 0.0
        self.loop.speed_limit = limit
        act, warp = self.tracked_traj, self.loop.warp
        if act is None or warp is None or act.start is None:
            return
        if t is None:
            last = self.loop.odom[0] if self.loop.odom is not None else act.start
            t = max(0.0, (last - act.start) / 1e9)
        tau = warp.tau(t)[0]
        pts = act.traj.points
        peak = peak_speed([p.t for p in pts], [p.v for p in pts], tau)
        scale = 1.0 if limit <= 0.0 or peak <= limit else limit / peak
        if scale != warp.scale:
            warp.set_scale(t, scale)
            self.get_logger().info(
                f'speed limit {limit:g} m/s: the {act.source} runs at {scale:.4g} of its '
                f'timing from {t:.3f} s (peak {peak:.4g} m/s ahead)')

    def _on_activate(self, act: ActiveTrajectory) -> None:
        """
        Announce the trajectory tracked (a new one, or a new start of the one in force).

        A new trajectory (or plan) resets the goal, the progress and the speed
        limit's re-timing; a re-timed one (a gap moved its start) keeps them.
        """
        assert act.start is not None
        if act is not self.tracked_traj:
            # a new trajectory (or plan): its goal is not reached, its progress starts now
            self.goal.reset()
            self.progress.reset()
            pts = act.traj.points
            self.remaining = Remaining([p.t for p in pts], [p.x for p in pts],
                                       [p.y for p in pts])
            self.tracked_traj = act
            self.loop.warp = TimeWarp()
            self._apply_speed_limit(0.0)
            self.goal_pub.publish(Bool(data=False))
        self._announce(act)

    def _announce(self, act: ActiveTrajectory) -> None:
        """
        Publish ``act`` on ``active_trajectory`` with its resolved start.

        The message is serialized once per trajectory (a received trajectory's
        own bytes are kept, so even a large one costs no conversion; a large
        plan is serialized by the worker thread); a new start only rewrites
        the header stamp in the bytes.
        """
        assert act.start is not None
        wire = next((w for t, w in self._wires if t is act.traj), None)
        if wire is not None:
            self.active_pub.publish(cdr.with_header_stamp_cdr(wire, act.start))
        elif self.lockstep or len(act.traj.points) <= _ASYNC_POINTS:
            self._publish_active((act.traj, act.start, act.frame))
        else:   # built by the worker: seconds of this thread for 50,000 points
            self._start_worker()
            self._jobs.put(('active', (act.traj, act.start, act.frame), None))

    def _keep_wire(self, traj: Any, wire: bytes) -> None:
        """Remember the serialized form of a trajectory (the last few)."""
        self._wires.append((traj, wire))
        del self._wires[:-_WIRES_KEPT]

    def _publish_active(self, what: tuple[Any, int, str]) -> None:
        """Serialize (trajectory, start [ns], frame), keep it, publish on ``active_trajectory``."""
        traj, start, frame = what
        try:
            wire = serialize_message(encode.trajectory_to_msg(traj, start, frame))
        except ValueError as exc:
            self.get_logger().error(f'active_trajectory not published: {exc}')
            return
        self._keep_wire(traj, wire)
        self.active_pub.publish(cdr.with_header_stamp_cdr(wire, start))

    # outputs --------------------------------------------------------------------------------
    def stop_command(self, stamp: int) -> Any:
        """Return the stop command: zero velocity, or zero torque with the brake flag."""
        if self.cmd_vel_mode:
            return (encode.velocity_to_twist_stamped(0.0, 0.0, stamp, self.pm.flat['frame_id'])
                    if self.stamped else encode.velocity_to_twist(0.0, 0.0))
        return encode.torques_to_msg(0.0, 0.0, self.joint_order, stamp, brake=True)

    def _messages(self, step: Step) -> tuple[Any, Any, bool]:
        """Return the command, the controller_state (messages or bytes), and if it is a stop."""
        stamp, cmd = step.stamp, step.cmd
        t = ifc.ns_to_sec(stamp)
        # the controller_state is built only when it can reach a reader (None otherwise)
        want_state = self.lockstep or self.state_readers()
        if cmd is None:
            return self.stop_command(stamp), (encode.stop_state_msg(t, step.status,
                                                                    self.loop.rejected,
                                                                    self.goal.reached)
                                              if want_state else None), True
        try:
            if self.cmd_vel_mode:
                out: Any = (encode.velocity_to_twist_stamped(step.v, step.w, stamp,
                                                             self.pm.flat['frame_id'])
                            if self.stamped else encode.velocity_to_twist(step.v, step.w))
            else:   # serialized: no message object, no rclpy conversion (the fleet's cost)
                out = cdr.torques_cdr(cmd.tau_r, cmd.tau_l, self.joint_order, stamp)
            state: Any = (cdr.controller_state_cdr(t, cmd, step.status, False,
                                                   self.loop.rejected, step.held,
                                                   self.goal.reached, self.feedback)
                          if want_state else None)
        except outgoing.NonFiniteError as exc:
            self.get_logger().warning(f'status {ifc.STATUS_NOT_FINITE}: {exc}; stop')
            return self.stop_command(stamp), (encode.stop_state_msg(t, ifc.STATUS_NOT_FINITE,
                                                                    self.loop.rejected)
                                              if want_state else None), True
        return out, state, False

    def _emit(self, steps: list[Step]) -> None:
        for step in steps:
            if step.cmd is not None and self._check_step(step):
                step = self._no_progress(step)
            out, state, stop = self._messages(step)
            if not stop:
                self._note_step(step)
                if self._stop_at_end(step):   # at_end stop: held at the end, a stop instead
                    out, stop = self.stop_command(step.stamp), True
            self.last_command = out
            self.outbox.append((out, state, stop))
        self._flush()

    def _check_step(self, step: Step) -> bool:
        """Goal and progress checks of a tracking step; True: no progress (stop instead)."""
        x, y, theta, v, w = self.loop.step_state[:5]
        ref = step.ref
        assert ref is not None
        ended = self.loop.trajectory_over(step.stamp)
        cross, along, heading = frame_errors(x, y, theta, ref.x, ref.y, ref.theta)
        left = ((0.0, 0.0) if self.remaining is None or self.loop.cfg.reference_input ==
                'points' else self.remaining.at(ref.t, ref.x, ref.y))
        scale = self.loop.warp.scale if self.loop.warp is not None else 1.0
        self.feedback = Feedback(cross, along, heading, left[0], left[1] / scale, scale)
        if self.goal.update(ended, math.hypot(ref.x - x, ref.y - y), ref.theta - theta, v, w):
            self.goal_pub.publish(Bool(data=True))
            self.get_logger().info(f'goal reached at {ifc.ns_to_sec(step.stamp):.3f} s')
        failed = self.progress.failed
        stalled = self.progress.update(ifc.ns_to_sec(step.stamp), x, y, ref.x, ref.y,
                                       not ended)
        if stalled and not failed:
            p = self.progress
            self.get_logger().warning(
                f'status {ifc.STATUS_NO_PROGRESS}: no progress: the robot stayed within '
                f'{p.radius} m for more than {p.time} s while its reference moved on; '
                'commanding a stop '
                '(until a new trajectory or plan)')
        return stalled

    def _no_progress(self, step: Step) -> Step:
        """Return the stop that replaces a tracking step without progress."""
        self.loop.catching_up = True   # tracking resumes within the catch-up bound
        return Step(step.stamp, ifc.STATUS_NO_PROGRESS, None, 0.0, 0.0, False, step.ref)

    def _stop_at_end(self, step: Step) -> bool:
        """Whether ``at_end: stop`` turns this held step past the trajectory's end into a stop."""
        return (step.held and not self.lockstep and self.pm.flat['at_end'] == 'stop'
                and self.loop.trajectory_over(step.stamp))

    def _note_step(self, step: Step) -> None:
        """Diagnostics: count a tracking step, its saturation and its error."""
        cmd = step.cmd
        assert cmd is not None
        self.rate_meter.tick(time.monotonic())
        self.saturated.append(bool(int(cmd.saturation)))
        self.last_error = math.hypot(float(cmd.xe), float(cmd.ye))

    def _send_command(self, out: Any, stop: bool) -> None:
        """Publish a command; a stop only ``stop_repeats`` times in a row."""
        if not stop:
            if not self.tracking_since_stop:
                self.get_logger().info(f'tracking: commands on {self.cmd_pub.topic_name}')
            self.tracking_since_stop = True
            self.tracked = True
            self.stops_sent = 0
        elif self.stops_sent >= self.stop_repeats:
            return
        else:
            self.stops_sent += 1
            if self.stops_sent == self.stop_repeats:
                self.tracking_since_stop = False
                self.get_logger().info(
                    f'stop sent {self.stop_repeats} times: no command on '
                    f'{self.cmd_pub.topic_name} until tracking resumes')
        self.cmd_pub.publish(out)
        self.commands_sent += 1

    def _flush(self) -> None:
        """Publish queued commands once the command topic has a subscriber (lockstep start)."""
        if self.lockstep and not self.outbox and self.loop.steps == 0:
            now = time.monotonic()
            if now - self.last_wait_state >= _WAIT_PERIOD:  # alive, waiting for inputs
                self.last_wait_state = now
                status, detail = self.loop.safety_status(now)
                self.loop._report(ifc.STATUS_WAITING, detail)
                self._drain_log()
                self.state_pub.publish(encode.controller_state_msg(
                    ifc.ns_to_sec(max(0, self.get_clock().now().nanoseconds)), None,
                    ifc.STATUS_WAITING, False, self.loop.rejected))
        if self.lockstep and self.outbox and not self._lockstep_readers():
            return
        for out, state_msg, stop in self.outbox:
            self._send_command(out, stop)
            if state_msg is not None:   # None: no reader when it was built (_messages)
                self.state_pub.publish(state_msg)
        self.outbox.clear()

    def _lockstep_readers(self) -> bool:
        """
        Say whether the lockstep run may start: its per-step topics have their readers.

        The loop waits for the first command, so holding it holds the run: a
        recorder whose readers matched late would otherwise miss the first rows
        (volatile topics keep nothing for a reader that comes later).
        """
        if not self.readers_ready:
            f = self.pm.flat
            have = (self.cmd_pub.get_subscription_count(),
                    self.state_pub.get_subscription_count())
            need = (f['lockstep_command_subscribers'], f['lockstep_state_subscribers'])
            self.readers_ready = have[0] >= need[0] and have[1] >= need[1]
            if not self.readers_ready:
                self.get_logger().info(
                    f'lockstep: first command held for the readers (have, need): '
                    f'{self.cmd_pub.topic_name} {have[0]}/{need[0]}, '
                    f'{self.state_pub.topic_name} {have[1]}/{need[1]}',
                    throttle_duration_sec=2.0)
        return self.readers_ready

    def publish_stop(self, status: int, detail: str = '') -> None:
        """Publish a stop command and its controller_state (status ``status``)."""
        now = max(0, self.get_clock().now().nanoseconds)
        step = self.loop.stop(now, status, detail)
        self._drain_log()
        self._emit([step])

    def compute(self, stamp: int, state: tuple[float, ...], ref: Reference) -> Command:
        """One control step on (odometry, reference); publishes the command and the state."""
        step = self.loop.compute(stamp, state, ref)
        self._emit([step])
        self._drain_log()
        assert step.cmd is not None or step.status != STATUS_TRACKING
        return step.cmd  # type: ignore[return-value]

    def _tick(self) -> None:
        """Step on the latest odometry and reference, or a stop (timer tick or odom arrival)."""
        if self.raw_taker is not None and self.raw_taker.pending:
            self.raw_taker.deliver()   # trajectories and plans taken by its thread
        if self._ready:
            self._apply_ready()
        self.last_tick_wall = time.monotonic()
        now = now_ns(self.get_clock())
        step = self.loop.tick(now, self.last_tick_wall)
        self._emit([step])
        self._drain_log()

    def _watchdog(self) -> None:
        """
        Steady-clock check while no control step runs.

        On sim time the control timer stands still without /clock (before the
        robot starts, or when it died); with ``trigger: odom`` no step runs
        while no odometry comes. The status (waiting, stale) and a stop are
        then published from here: a new status at the first check that sees it
        (within ``max(dt, _WAIT_PERIOD / 2)`` of it), an unchanged one again
        every ``_WAIT_PERIOD`` of wall time.
        """
        if self.raw_taker is not None and self.raw_taker.pending:
            self.raw_taker.deliver()   # trajectories and plans taken by its thread
        if self._ready:
            self._apply_ready()
        wall = time.monotonic()
        if wall - self.last_tick_wall <= max(2.0 * self.dt, _WAIT_PERIOD):
            return
        status, detail = self.loop.watchdog_status(wall)
        if status == STATUS_TRACKING:
            return
        # a new status (odometry just went stale) is published at this tick; an unchanged
        # one is repeated every _WAIT_PERIOD
        if status == self.last_wait_status and wall - self.last_wait_state < _WAIT_PERIOD:
            return
        self.last_wait_state = wall
        self.last_wait_status = status
        self.publish_stop(status, detail)

    def publish_diagnostics(self) -> None:
        """Publish the loop's health on ``/diagnostics`` (status, input ages, error, rate)."""
        if self.diag_pub is None:
            return
        wall = time.monotonic()
        lp = self.loop
        status, _detail = lp.safety_status(wall)
        tracking = status == STATUS_TRACKING and self.tracking_since_stop
        text = ifc.STATUS_TEXT.get(status, str(status)) if not tracking else 'tracking'
        if tracking and lp.not_following:   # cmd_vel: the robot does not follow (WARN)
            text = 'robot not following'
        if self.progress.failed:
            text = ifc.STATUS_TEXT[ifc.STATUS_NO_PROGRESS]
        ages: dict[str, float | None] = {
            'odom': None if lp.odom_fresh.last is None else wall - lp.odom_fresh.last}
        if lp.cfg.reference_input == 'points':
            ages['reference'] = (None if lp.ref_fresh.last is None
                                 else wall - lp.ref_fresh.last)
            if lp.finished:
                ages.pop('reference')
        elif not lp.trajs:
            ages['trajectory'] = None
        if lp.cfg.lockstep or lp.cfg.odom_timeout <= 0.0:
            lim = dg.DiagnosticLimits(input_warn_age=1e6, input_error_age=1e6)
        else:
            to = lp.cfg.odom_timeout
            lim = dg.DiagnosticLimits(input_warn_age=min(0.1, to), input_error_age=to)
        rate = self.rate_meter.rate(wall) if tracking and not lp.cfg.lockstep else None
        sat = (sum(self.saturated) / len(self.saturated)) if self.saturated else None
        st = dg.loop_status(
            f'{self.get_fully_qualified_name()}: control loop',
            self.get_namespace().strip('/') or 'smc_tracker', text, ages,
            tracking_error=self.last_error if tracking else None, saturation=sat,
            rate=rate, nominal_rate=(1.0 / self.dt) if rate is not None else None, limits=lim,
            extra={'steps': str(lp.steps), 'rejected': str(lp.rejected),
                   'commands sent': str(self.commands_sent),
                   **self._feedback_values(tracking),
                   'goal reached': 'true' if self.goal.reached else 'false',
                   'progress': 'none' if self.progress.failed else 'ok'})
        self.diag_pub.publish(dg.diagnostic_array(self.get_clock().now().to_msg(), [st]))

    def _feedback_values(self, tracking: bool) -> dict[str, str]:
        """Return the /diagnostics values of the last tracking step's feedback (none if idle)."""
        fb = self.feedback
        if fb is None or not tracking:
            return {}
        return {'cross-track error': f'{fb.cross_track:.4g} m',
                'along-track error': f'{fb.along_track:.4g} m',
                'heading error': f'{fb.heading_error:.4g} rad',
                'remaining distance': f'{fb.remaining_distance:.4g} m',
                'remaining time': f'{fb.remaining_time:.4g} s'}

    def destroy_node(self) -> None:
        """Stop the raw-take thread and destroy its subscriptions, then the node."""
        if self.raw_taker is not None:
            self.raw_taker.close()
            self.raw_taker = None
        super().destroy_node()

    def on_shutdown(self) -> None:
        """
        Publish the final stop command (SIGINT / SIGTERM).

        The process then waits until it is acknowledged, as for every message of
        every node (``node_main.wait_for_acks``, from ``run_node`` or the fleet).
        A controller that never sent a tracking command publishes nothing and
        logs nothing here (quiet when idle: the robot was never moved by it).
        """
        if not self.tracked:
            return
        self.stops_sent = 0          # a final stop is sent even by an idle controller
        for _ in range(max(1, self.stop_repeats)):   # stop_repeats 0: the state only
            self.publish_stop(ifc.STATUS_SHUTDOWN, ': final stop')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``smc_controller`` (``managed: true``: the lifecycle node)."""
    from smc_tracker.ros.managed import make_controller
    raise SystemExit(run_node(make_controller, 'smc_controller', args))


if __name__ == '__main__':
    main()
