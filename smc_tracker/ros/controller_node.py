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
serialized (``wire.torques_cdr``, ``controller_state_cdr``), the
odometry is read from its bytes (``wire.odom_from_cdr``). The ``trajectory`` and
``plan`` subscriptions are raw too: a message over ``max_trajectory_points`` is refused
undeserialized, a large one converted by a worker thread outside lockstep
(``ros/trajectory_intake.py``). A one-point trajectory is an untimed go-to, timed from
the robot at ``goto_speed`` (``path_timing.time_goto``). Every trajectory it starts
tracking is republished, with its resolved start stamp, on
``active_trajectory`` (transient local) for RViz and bags (``ros/announce.py``).

With ``lockstep`` it computes exactly once per odometry stamp, the
trajectory time snapped to k dt, so that the lockstep run equals the offline
simulation. Fail-safe behaviour (``docs/faults.md``): bad messages are
rejected and counted, stale inputs and clock jumps command a stop, a bad
trajectory or plan is refused with an error naming the point and field (no
motion if there is no other), and on SIGINT / SIGTERM it publishes a final stop.

Quiet when idle: no command is published before the controller tracks (it
says so in ``controller_state``, status 1, and in the log). A stop publishes
the zero command ``stop_repeats`` times (one per status period), then the
command topic stays silent until tracking resumes (``ros/command_gate.py``). Every
endpoint is made through :mod:`smc_tracker.ros.qos` (``qos_overrides.*`` parameters), and
``/diagnostics`` carries the loop's health every ``diagnostics_period``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from smc_tracker import interface as ifc
from smc_tracker.core.controllers import Command, ControllerParams, traction_warning
from smc_tracker.core.references import Reference
from smc_tracker.params import controller_params_from
from smc_tracker.ros import diagnostics as dg
from smc_tracker.ros import intake_participant, raw_take
from smc_tracker.ros import qos as rq
from smc_tracker.ros.announce import Announcer
from smc_tracker.ros.command_gate import CommandGate, ReaderGate
from smc_tracker.ros.controller_health import ControllerHealth
from smc_tracker.ros.controller_loop import ActiveTrajectory, ControllerLoop, LoopConfig, Step
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.fastpath import now_ns, ReaderCheck
from smc_tracker.ros.goal_checker import GoalChecker, GoalTolerances
from smc_tracker.ros.node_main import log_lines, run_node
from smc_tracker.ros.params import ParameterManager
from smc_tracker.ros.progress_checker import ProgressChecker
from smc_tracker.ros.speed_limit import limit_scale, TimeWarp
from smc_tracker.ros.tracking_feedback import Feedback, frame_errors, Remaining
from smc_tracker.ros.trajectory_intake import Raw, TrajectoryIntake, Twin, Worker
from smc_tracker.ros.watchdog import Beat, Watchdog
from smc_tracker.wire import cdr, decode, encode, outgoing, received
from std_msgs.msg import Bool, Float64, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['SmcController', 'main']

STATUS_TRACKING = ifc.STATUS_TRACKING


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
        self.wall = time.monotonic   # the steady clock of the freshness and watchdog [s]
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
        self.topic_speed_limit = 0.0                  # [m/s] from the speed_limit topic
        self.outbox: list[tuple[Any, Any, bool]] = []   # (cmd, state, stop): messages or bytes
        self.last_command: Any = None
        # the output policies (rclpy-free): ros/command_gate.py, ros/watchdog.py
        self.reader_gate = ReaderGate(f['lockstep_command_subscribers'],
                                      f['lockstep_state_subscribers'])
        self.watchdog_timing = Watchdog(self.dt, self.wall)
        self.wait_beat = Beat(clock=self.wall)
        self.health = ControllerHealth()
        # large trajectories and plans, large announcements: a worker thread
        # (ros/trajectory_intake.py, ros/announce.py)
        self.worker = Worker()
        self._jobs = self.worker.jobs
        self.raw_taker: raw_take.RawTaker | None = None
        self.intake_host: intake_participant.Intake | None = None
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
            self.gate = CommandGate(f['stop_repeats'], self.cmd_pub.topic_name)
            self.state_pub = rq.create_publisher(self, Float64MultiArray, ifc.CONTROLLER_STATE,
                                                 out)
            self.state_readers = ReaderCheck(self.state_pub)
            self.active_pub = rq.create_publisher(self, MultiDOFJointTrajectory,
                                                  ifc.ACTIVE_TRAJECTORY, latched)
            self.announcer = Announcer(self.active_pub, self.worker, self.lockstep,
                                       self.get_logger())
            self._wires = self.announcer.wires
            self.intake = TrajectoryIntake(self, self.worker, self.announcer.keep)
            self._raw_subs = self.intake.subs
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
                # max_trajectory_points refused before rclpy deserializes it; latched and
                # volatile publishers alike (ros/trajectory_intake.py)
                # taken by a thread of their own, rcl's take with the interpreter lock
                # released (ros/raw_take.py): rclpy's holds it (0.1 to 0.2 s for 37 MB, in
                # which no step runs); lockstep keeps the executor's take (its order).
                # Outside lockstep on a participant of their own (ros/intake_participant.py):
                # a large message is not reassembled on the threads that bring the odometry
                taken = not self.lockstep and raw_take.available()
                if taken and f['intake_participant']:
                    self.intake_host = intake_participant.acquire(self)
                host = self.intake_host
                self.intake.twin_subscriptions(MultiDOFJointTrajectory, ifc.TRAJECTORY,
                                               'trajectory', host)
                self.intake.twin_subscriptions(Path, ifc.PLAN, 'plan', host)
                if taken:
                    self.raw_taker = raw_take.RawTaker(
                        self if host is None else host.node, self._raw_subs,
                        destroy=None if host is None else host.destroy_subscription)
                rq.create_subscription(self, Float64, ifc.SPEED_LIMIT, self._on_speed_limit,
                                       rel)
            self.diag_pub: Any = None
            if f['diagnostics_period'] > 0.0:
                self.diag_pub = rq.create_publisher(self, DiagnosticArray, ifc.DIAGNOSTICS,
                                                    ifc.QOS_DIAGNOSTICS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.diag_pub is not None:
            self.diag_timer = self.create_timer(f['diagnostics_period'], self.publish_diagnostics,
                                                clock=steady)
        self.timer: Any = None
        if self.lockstep:
            self.timer = self.create_timer(0.02, self._flush, clock=steady)
        else:
            if not self.odom_triggered:
                self.timer = self.create_timer(self.dt, self._tick)
            # with trigger odom the steps run in _on_odom: the watchdog covers odometry that
            # stopped coming; a frozen node clock (sim time without /clock) must not hide
            # dead inputs
            self.watchdog = self.create_timer(
                self.watchdog_timing.period(self.odom_triggered), self._watchdog, clock=steady)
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
            f'{f["reference_input"]} arrive; a stop sends {self.gate.stop_repeats} zero '
            'commands')
        rq.unused_overrides(self)

    # the loop's counts under the node's names (tests, benches) ------------------------------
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
        if self.loop.log:   # the usual step: nothing to log
            log_lines(self.get_logger(), self.loop.log)

    # inputs -----------------------------------------------------------------------------
    def _take_inputs(self) -> None:
        """Take the trajectories and plans the raw-take and worker threads have for this one."""
        if self.raw_taker is not None and self.raw_taker.pending:
            self.raw_taker.deliver()   # trajectories and plans taken by its thread
        if self.intake.ready:
            self.intake.take_ready()

    def _on_odom(self, msg: bytes) -> None:
        self._take_inputs()
        wall = self.wall()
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
        if not ok:
            if self.odom_triggered:
                self._tick()
        elif self.lockstep:
            self._emit(self.loop.lockstep_steps(wall))
        elif self.odom_triggered:
            self._tick()
        self._drain_log()

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = decode.msg_to_reference(msg)
        except ValueError as exc:
            self.loop.reject('reference', str(exc))
            self._drain_log()
            return
        self.loop.on_reference_point(stamp, ref, self.wall())
        if self.lockstep:
            self._emit(self.loop.lockstep_steps(self.wall()))
        self._drain_log()

    def _on_finished(self, msg: Bool) -> None:
        self.loop.on_finished(bool(msg.data))
        self._drain_log()

    def _on_raw(self, source: str, raw: Raw, twin: Twin | None) -> None:
        """Take a serialized trajectory or plan (``ros/trajectory_intake.py``)."""
        self.intake.on_raw(source, raw, twin)

    def _on_trajectory_raw(self, raw: bytes) -> None:
        """Take a serialized trajectory (no twin filter: one subscription)."""
        self._on_raw('trajectory', raw, None)

    def _on_plan_raw(self, raw: bytes) -> None:
        """Take a serialized plan (no twin filter: one subscription)."""
        self._on_raw('plan', raw, None)

    def _on_trajectory(self, msg: MultiDOFJointTrajectory) -> None:
        """Take a trajectory message (deserialized), on this thread."""
        self.intake.on_message('trajectory', msg)

    def _on_plan(self, msg: Path) -> None:
        """Take a plan message (deserialized), on this thread."""
        self.intake.on_message('plan', msg)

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
        scale, peak = limit_scale(limit, act.traj.points, warp, t)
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
        self.announcer.announce(act)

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
                assert step.cmd is not None
                self.health.note(step.cmd, self.wall())
                # at_end stop: held at the end, a stop instead (ros/command_gate.py)
                if self.gate.stops_at_end(self.pm.flat['at_end'], self.lockstep, step.held,
                                          step.held and self.loop.trajectory_over(step.stamp)):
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
                'commanding a stop (until a new trajectory or plan)')
        return stalled

    def _no_progress(self, step: Step) -> Step:
        """Return the stop that replaces a tracking step without progress."""
        self.loop.catching_up = True   # tracking resumes within the catch-up bound
        return Step(step.stamp, ifc.STATUS_NO_PROGRESS, None, 0.0, 0.0, False, step.ref)

    def _send_command(self, out: Any, stop: bool) -> None:
        """Publish a command if the gate lets it through (a stop only ``stop_repeats`` times)."""
        if self.gate.admit(stop):
            self.cmd_pub.publish(out)
        if self.gate.log:
            log_lines(self.get_logger(), self.gate.log)

    def _flush(self) -> None:
        """Publish queued commands once the command topic has a subscriber (lockstep start)."""
        if self.lockstep and not self.outbox and self.loop.steps == 0:
            now = self.wait_beat.due()
            if now is not None:  # alive, waiting for inputs
                self.loop._report(ifc.STATUS_WAITING, self.loop.safety_status(now)[1])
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
        """Say whether the lockstep run may start: its per-step topics have their readers."""
        gate = self.reader_gate
        if gate.check(lambda: (self.cmd_pub.get_subscription_count(),
                               self.state_pub.get_subscription_count())):
            return True
        self.get_logger().info(
            f'lockstep: first command held for the readers (have, need): '
            f'{self.cmd_pub.topic_name} {gate.have[0]}/{gate.need[0]}, '
            f'{self.state_pub.topic_name} {gate.have[1]}/{gate.need[1]}',
            throttle_duration_sec=2.0)
        return False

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
        self._take_inputs()
        wall = self.watchdog_timing.ticked()
        step = self.loop.tick(now_ns(self.get_clock()), wall)
        self._emit([step])
        self._drain_log()

    def _watchdog(self) -> None:
        """
        Steady-clock check while no control step runs (ros/watchdog.py).

        On sim time the control timer stands still without /clock; with
        ``trigger: odom`` no step runs while no odometry comes. The status
        (waiting, stale) and a stop are then published from here.
        """
        self._take_inputs()
        wall = self.watchdog_timing.idle()
        if wall is None:
            return
        status, detail = self.loop.watchdog_status(wall)
        if self.watchdog_timing.due(wall, status):
            self.publish_stop(status, detail)

    def publish_diagnostics(self) -> None:
        """Publish the loop's health on ``/diagnostics`` (ros/controller_health.py)."""
        if self.diag_pub is None:
            return
        st = self.health.status(self, self.wall())
        self.diag_pub.publish(dg.diagnostic_array(self.get_clock().now().to_msg(), [st]))

    def destroy_node(self) -> None:
        """Stop the raw-take thread and destroy its subscriptions, then the node."""
        if self.raw_taker is not None:
            self.raw_taker.close()
            self.raw_taker = None
        if self.intake_host is not None:
            self.intake_host.release()
            self.intake_host = None
        super().destroy_node()

    def on_shutdown(self) -> None:
        """
        Publish the final stop command (SIGINT / SIGTERM).

        The process then waits until it is acknowledged, as for every message of
        every node (``node_main.wait_for_acks``, from ``run_node`` or the fleet).
        A controller that never sent a tracking command publishes nothing and
        logs nothing here (quiet when idle: the robot was never moved by it).
        """
        for _ in range(self.gate.final_stops()):   # stop_repeats 0: the state only
            self.publish_stop(ifc.STATUS_SHUTDOWN, ': final stop')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``smc_controller`` (``managed: true``: the lifecycle node)."""
    from smc_tracker.ros.managed import make_controller
    raise SystemExit(run_node(make_controller, 'smc_controller', args))


if __name__ == '__main__':
    main()
