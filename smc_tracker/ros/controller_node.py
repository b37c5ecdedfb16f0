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
at rest) plus ``controller_state`` every step. Every trajectory it starts
tracking is republished, with its resolved start stamp, on
``active_trajectory`` (transient local) for RViz and bags.

With ``lockstep`` it computes exactly once per odometry stamp, the
trajectory time snapped to k dt, so that the lockstep run equals the offline
simulation. Fail-safe behaviour (``docs/faults.md``): bad messages are
rejected and counted, stale inputs and clock jumps command a stop, a bad
trajectory or plan is refused with an error naming the point and field (no
motion if there is no other), and on SIGINT / SIGTERM it publishes a final stop.
"""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from smc_tracker.core.config import controller_params_from
from smc_tracker.core.controllers import Command, ControllerParams
from smc_tracker.core.path_timing import PlanLimits, time_plan
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import TrajectoryError
from smc_tracker.ros import conversions as cv
from smc_tracker.ros.controller_loop import ActiveTrajectory, ControllerLoop, LoopConfig, Step
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager
from std_msgs.msg import Bool, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['SmcController', 'main']

STATUS_TRACKING = cv.STATUS_TRACKING
_WAIT_PERIOD = 0.05  # [s] wall: status period while the control timer does not run


class SmcController(Node):
    """Approach-angle SMC (or a baseline) closing the loop over topics."""

    def __init__(self) -> None:
        super().__init__('smc_controller')
        self.pm: ParameterManager[ControllerParams] = ParameterManager(
            self, 'smc_controller', controller_params_from, self._on_params)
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
        self.outbox: list[tuple[Any, Float64MultiArray]] = []
        self.last_command: Any = None
        self.last_tick_wall = -1e9                      # [s] monotonic, last control tick
        self.last_wait_state = 0.0                      # [s] monotonic
        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # lockstep runs as fast as the robot and the controller answer each other: a deeper
        # history keeps every message for a slower reader (the recorder)
        out = QoSProfile(depth=1000 if self.lockstep else 10,
                         reliability=ReliabilityPolicy.RELIABLE)
        if self.cmd_vel_mode:
            self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                                 'cmd_vel', out)
        else:
            self.cmd_pub = self.create_publisher(Float64MultiArray, 'wheel_torques', out)
        self.state_pub = self.create_publisher(Float64MultiArray, 'controller_state', out)
        self.active_pub = self.create_publisher(MultiDOFJointTrajectory, 'active_trajectory',
                                                latched)
        self.create_subscription(Odometry, 'odom', self._on_odom, rel)
        if f['reference_input'] == 'points':
            self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference,
                                     rel)
            self.create_subscription(Bool, 'reference_finished', self._on_finished, latched)
        else:
            self.create_subscription(MultiDOFJointTrajectory, 'trajectory', self._on_trajectory,
                                     latched)
            self.create_subscription(Path, 'plan', self._on_plan, latched)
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
            f'{"cmd_vel" if self.cmd_vel_mode else "wheel_torques"}, lockstep={self.lockstep}, '
            f'trigger={self.trigger}, reference_input={f["reference_input"]}, '
            f'odom_timeout={f["odom_timeout"]} s, reference_timeout={f["reference_timeout"]} s')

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
    def _on_odom(self, msg: Odometry) -> None:
        wall = time.monotonic()
        try:
            stamp, state = cv.odom_to_state(msg)
        except ValueError as exc:
            self.loop.reject('odom', str(exc))
            if self.odom_triggered:
                self._tick()  # the stop for a rejected input, now
            self._drain_log()
            return
        if self.loop.answered(stamp):
            if stamp == self.loop.last_answered and self.last_command is not None:
                self.cmd_pub.publish(self.last_command)  # the robot resent: answer again
            return
        ok = self.loop.on_odometry(stamp, state, cv.frame_of(msg), wall)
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

    def _messages(self, step: Step) -> tuple[Any, Float64MultiArray]:
        stamp, cmd = step.stamp, step.cmd
        t = cv.ns_to_sec(stamp)
        if cmd is None:
            return self.stop_command(stamp), cv.stop_state_msg(t, step.status,
                                                               self.loop.rejected)
        try:
            if self.cmd_vel_mode:
                out: Any = (cv.velocity_to_twist_stamped(step.v, step.w, stamp,
                                                         self.pm.flat['frame_id'])
                            if self.stamped else cv.velocity_to_twist(step.v, step.w))
            else:
                out = cv.torques_to_msg(cmd.tau_r, cmd.tau_l, self.joint_order, stamp)
            state = cv.controller_state_msg(t, cmd, step.status, False, self.loop.rejected,
                                            step.held)
        except cv.NonFiniteError as exc:
            self.get_logger().warning(f'status {cv.STATUS_NOT_FINITE}: {exc}; stop')
            return self.stop_command(stamp), cv.stop_state_msg(t, cv.STATUS_NOT_FINITE,
                                                               self.loop.rejected)
        return out, state

    def _emit(self, steps: list[Step]) -> None:
        for step in steps:
            out, state = self._messages(step)
            self.last_command = out
            self.outbox.append((out, state))
        self._flush()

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
        if self.lockstep and self.outbox and self.cmd_pub.get_subscription_count() < 1:
            return
        for out, state_msg in self.outbox:
            self.cmd_pub.publish(out)
            self.state_pub.publish(state_msg)
        self.outbox.clear()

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
        now = self.get_clock().now().nanoseconds
        step = self.loop.tick(now, self.last_tick_wall)
        self._emit([step])
        self._drain_log()

    def _watchdog(self) -> None:
        """
        Steady-clock check while no control step runs.

        On sim time the control timer stands still without /clock (before the
        robot starts, or when it died); with ``trigger: odom`` no step runs
        while no odometry comes. The status (waiting, stale) and a stop are
        then published from here, every ``_WAIT_PERIOD`` of wall time.
        """
        wall = time.monotonic()
        if wall - self.last_tick_wall <= max(2.0 * self.dt, _WAIT_PERIOD):
            return
        if wall - self.last_wait_state < _WAIT_PERIOD:
            return
        self.last_wait_state = wall
        status, detail = self.loop.watchdog_status(wall)
        if status != STATUS_TRACKING:
            self.publish_stop(status, detail)

    def on_shutdown(self) -> None:
        """Publish the final stop command (SIGINT / SIGTERM) and wait until it is delivered."""
        self.publish_stop(cv.STATUS_SHUTDOWN, ': final stop')
        for pub in (self.cmd_pub, self.state_pub):
            try:
                pub.wait_for_all_acked(Duration(seconds=0.5))
            except Exception:  # noqa: BLE001 (best effort: the process is exiting)
                pass


def main(args: list[str] | None = None) -> None:
    """Entry point of ``smc_controller``."""
    raise SystemExit(run_node(SmcController, 'smc_controller', args))


if __name__ == '__main__':
    main()
