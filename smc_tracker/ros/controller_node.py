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
``wheel_torques`` or ``cmd_vel`` (the accelerations integrated over the
measured odometry period, within ``limits.*``; zero while the robot is held
at rest) plus ``controller_state`` every step (not published while it has no
subscriber, unless its durability is overridden: a volatile topic would
deliver it to no one). The torque commands and ``controller_state`` go out
serialized (``conversions.torques_cdr``, ``controller_state_cdr``), the
odometry is read from its bytes (``conversions.odom_from_cdr``). Every trajectory it starts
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
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from smc_tracker import interface as ifc
from smc_tracker.core.controllers import Command, ControllerParams, traction_warning
from smc_tracker.core.path_timing import PlanLimits, time_plan
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import TrajectoryError
from smc_tracker.params import controller_params_from
from smc_tracker.ros import conversions as cv
from smc_tracker.ros import diagnostics as dg
from smc_tracker.ros import qos as rq
from smc_tracker.ros.controller_loop import ActiveTrajectory, ControllerLoop, LoopConfig, Step
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.fastpath import now_ns, ReaderCheck
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager
from std_msgs.msg import Bool, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['SmcController', 'main']

STATUS_TRACKING = cv.STATUS_TRACKING
_WAIT_PERIOD = 0.05  # [s] wall: status period while the control timer does not run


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
            max_points=f['max_trajectory_points'], measured_period=f['measured_period']))
        self.loop.on_activate = self._on_activate
        self.outbox: list[tuple[Any, Any, bool]] = []   # (cmd, state, stop): messages or bytes
        self.stop_repeats: int = f['stop_repeats']
        self.stops_sent = self.stop_repeats   # idle: no command until it tracks
        self.commands_sent = 0
        self.tracking_since_stop = False
        self.last_command: Any = None
        self.readers_ready = False   # lockstep: the per-step topics' readers have matched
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
            # raw: the odometry is read from its bytes (conversions.odom_from_cdr), not
            # converted to a Python message first (about 150 us a message in a fleet)
            rq.create_subscription(self, Odometry, ifc.ODOM, self._on_odom, rel, raw=True)
            if f['reference_input'] == 'points':
                rq.create_subscription(self, MultiDOFJointTrajectory, ifc.REFERENCE,
                                       self._on_reference, rel)
                rq.create_subscription(self, Bool, ifc.REFERENCE_FINISHED, self._on_finished,
                                       latched)
            else:
                rq.create_subscription(self, MultiDOFJointTrajectory, ifc.TRAJECTORY,
                                       self._on_trajectory, latched)
                rq.create_subscription(self, Path, ifc.PLAN, self._on_plan, latched)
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
            self.loop.set_params(prm)
        self.get_logger().info(f'controller now {prm.controller}/{prm.law}, k1={prm.k1}, '
                               f'k2={prm.k2}, p={prm.p}')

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
        wall = time.monotonic()
        try:   # a raw subscription: the serialized message
            stamp, state, frame = cv.odom_from_cdr(msg)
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
        ok = self.loop.on_odometry(stamp, state, frame, wall)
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
            stamp, ref = cv.msg_to_reference(msg)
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

    def _on_trajectory(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            start, frame, traj = cv.msg_to_trajectory(msg, self.pm.flat['max_trajectory_points'])
        except ValueError as exc:
            self.loop.trajectory_error('trajectory', str(exc))
        else:
            self.loop.on_trajectory(start, frame, traj, 'trajectory')
            if self.lockstep:
                self._emit(self.loop.lockstep_steps(time.monotonic()))
        self._drain_log()

    def _on_plan(self, msg: Path) -> None:
        f = self.pm.flat
        try:
            stamp, frame, poses = cv.path_to_poses(msg)
            if len(poses) > f['max_trajectory_points']:
                text = (f'plan has {len(poses)} poses, more than max_trajectory_points = '
                        f'{f["max_trajectory_points"]}')
                raise TrajectoryError(text)
            start_state = self.loop.odom[1] if self.loop.odom is not None else None
            lim = PlanLimits(v_max=f['plan.v_max'], a_max=f['plan.a_max'],
                             lateral_a_max=f['plan.lateral_a_max'], w_max=f['plan.w_max'],
                             spacing=f['plan.spacing'], smoothing=f['plan.smoothing'],
                             join_distance=f['plan.join_distance'])
            traj = time_plan(poses, lim, start_state, f['max_trajectory_points'])
        except ValueError as exc:
            self.loop.trajectory_error('plan', str(exc))
        else:
            # a plan starts on the next control step (its stamp is when it was planned)
            del stamp
            self.loop.on_trajectory(0, frame, traj, 'plan')
        self._drain_log()

    def _on_activate(self, act: ActiveTrajectory) -> None:
        assert act.start is not None
        try:
            self.active_pub.publish(cv.trajectory_to_msg(act.traj, act.start, act.frame))
        except ValueError as exc:
            self.get_logger().error(f'active_trajectory not published: {exc}')

    # outputs --------------------------------------------------------------------------------
    def stop_command(self, stamp: int) -> Any:
        """Return the stop command: zero velocity, or zero torque with the brake flag."""
        if self.cmd_vel_mode:
            return (cv.velocity_to_twist_stamped(0.0, 0.0, stamp, self.pm.flat['frame_id'])
                    if self.stamped else cv.velocity_to_twist(0.0, 0.0))
        return cv.torques_to_msg(0.0, 0.0, self.joint_order, stamp, brake=True)

    def _messages(self, step: Step) -> tuple[Any, Any, bool]:
        """Return the command, the controller_state (messages or bytes), and if it is a stop."""
        stamp, cmd = step.stamp, step.cmd
        t = cv.ns_to_sec(stamp)
        # the controller_state is built only when it can reach a reader (None otherwise)
        want_state = self.lockstep or self.state_readers()
        if cmd is None:
            return self.stop_command(stamp), (cv.stop_state_msg(t, step.status,
                                                                self.loop.rejected)
                                              if want_state else None), True
        try:
            if self.cmd_vel_mode:
                out: Any = (cv.velocity_to_twist_stamped(step.v, step.w, stamp,
                                                         self.pm.flat['frame_id'])
                            if self.stamped else cv.velocity_to_twist(step.v, step.w))
            else:   # serialized: no message object, no rclpy conversion (the fleet's cost)
                out = cv.torques_cdr(cmd.tau_r, cmd.tau_l, self.joint_order, stamp)
            state: Any = (cv.controller_state_cdr(t, cmd, step.status, False,
                                                  self.loop.rejected, step.held)
                          if want_state else None)
        except cv.NonFiniteError as exc:
            self.get_logger().warning(f'status {cv.STATUS_NOT_FINITE}: {exc}; stop')
            return self.stop_command(stamp), (cv.stop_state_msg(t, cv.STATUS_NOT_FINITE,
                                                                self.loop.rejected)
                                              if want_state else None), True
        return out, state, False

    def _emit(self, steps: list[Step]) -> None:
        for step in steps:
            out, state, stop = self._messages(step)
            if not stop:
                self._note_step(step)
                if self._stop_at_end(step):   # at_end stop: held at the end, a stop instead
                    out, stop = self.stop_command(step.stamp), True
            self.last_command = out
            self.outbox.append((out, state, stop))
        self._flush()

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
                self.loop._report(cv.STATUS_WAITING, detail)
                self._drain_log()
                self.state_pub.publish(cv.controller_state_msg(
                    cv.ns_to_sec(max(0, self.get_clock().now().nanoseconds)), None,
                    cv.STATUS_WAITING, False, self.loop.rejected))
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
        text = cv.STATUS_TEXT.get(status, str(status)) if not tracking else 'tracking'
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
                   'commands sent': str(self.commands_sent)})
        self.diag_pub.publish(dg.diagnostic_array(self.get_clock().now().to_msg(), [st]))

    def on_shutdown(self) -> None:
        """
        Publish the final stop command (SIGINT / SIGTERM).

        The process then waits until it is acknowledged, as for every message of
        every node (``node_main.wait_for_acks``, from ``run_node`` or the fleet).
        """
        self.stops_sent = 0          # a final stop is sent even by an idle controller
        for _ in range(max(1, self.stop_repeats)):   # stop_repeats 0: the state only
            self.publish_stop(cv.STATUS_SHUTDOWN, ': final stop')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``smc_controller``."""
    raise SystemExit(run_node(SmcController, 'smc_controller', args))


if __name__ == '__main__':
    main()
