"""
Simulated differential-drive robot node (``sim_robot``).

Integrates the core model (:func:`~smc_tracker.core.model.step`, RK4 with the
accelerations held over ``dt``) with the seeded disturbance
(:class:`~smc_tracker.core.disturbance.DisturbanceSequence`, subtracted as in
(8)) and publishes ``odom`` (``nav_msgs/Odometry``) after every step.

Inputs: ``wheel_torques`` (torque mode: accelerations from (7)) or
``cmd_vel`` (velocity mode: the velocity is tracked with the acceleration
limits ``velocity.*``). Without a command for ``command_timeout`` the robot
brakes to rest (no disturbance while stopped: its brakes hold it); so it does
on a torque command with the ``brake`` flag (the controller's stop). A command
with a non-finite value is ignored.

Time: with ``publish_clock`` the robot owns the simulation time t_k = k dt,
publishes it on ``/clock`` before ``odom(t_k)`` and paces itself on the wall
clock (``real_time_factor``). With ``lockstep`` it steps only when the command
answering the last odometry has arrived (the first command after it), so the
run is deterministic and equals the offline simulation
``simulate(..., backend='scalar', yaw_through_quaternion=True)``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from smc_tracker import interface as ifc
from smc_tracker.core.disturbance import DisturbanceSequence
from smc_tracker.core.model import accel_from_torque, step
from smc_tracker.params import disturbance_params_from, robot_params_from
from smc_tracker.ros import conversions as cv
from smc_tracker.ros import diagnostics as dg
from smc_tracker.ros import qos as rq
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager
from std_msgs.msg import Float64MultiArray

__all__ = ['SimRobot', 'main']


_ABSURD = 1e6  # [N m] or [m/s, rad/s]: a command beyond this is refused as absurd


def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


class SimRobot(Node):
    """The simulated robot: dynamics + disturbance -> odometry (and /clock)."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        super().__init__('sim_robot', **kwargs)
        self.pm: ParameterManager[dict[str, Any]] = ParameterManager(
            self, 'sim_robot', dict, cli_args=kwargs.get('cli_args'))
        f = self.pm.flat
        self.robot = robot_params_from(f)
        self.dist = DisturbanceSequence(disturbance_params_from(f))
        self.dt: float = f['dt']                        # [s]
        self.k = 0                                       # steps done
        self.x: tuple[float, ...] = (f['initial.x'], f['initial.y'], f['initial.theta'],
                                     f['initial.v'], f['initial.w'])
        self.velocity_mode = f['input_mode'] == 'velocity'
        self.lockstep: bool = f['lockstep']
        self.publish_clock: bool = f['publish_clock']
        self.joint_order = tuple(f['joint_order'])
        self.cmd: tuple[float, float] | None = None     # torques [N m] or velocities
        self.brake = False                               # the last command asked for the brakes
        self.cmd_time_ns: int | None = None
        self.awaiting = False                            # lockstep: odom k out, no answer yet
        self.started = False
        self.stopped_reported = False
        self.finished = False
        self.last_publish = time.monotonic()
        self.last_cmd_wall: float | None = None          # [s] monotonic, last command taken
        self.odom_rate = dg.RateMeter(1.0)
        rel = ifc.QOS_INPUT
        # in lockstep the loop runs as fast as the controller answers: a deeper history
        # keeps every odometry message for a slower reader (recorder, test probe)
        odom_qos = ifc.qos_stream(bool(f['lockstep']))
        with declaring(self.pm):   # the qos_overrides.* parameters
            self.odom_pub = rq.create_publisher(self, Odometry, ifc.ODOM, odom_qos)
            self.clock_pub = None
            if self.publish_clock:
                self.clock_pub = rq.create_publisher(self, ClockMsg, ifc.CLOCK, ifc.QOS_CLOCK)
            if self.velocity_mode:
                mtype: Any = TwistStamped if f['cmd_vel_type'] == 'stamped' else Twist
                self.cmd_sub = rq.create_subscription(self, mtype, ifc.CMD_VEL,
                                                      self._on_cmd_vel, rel)
            else:
                self.cmd_sub = rq.create_subscription(self, Float64MultiArray,
                                                      ifc.WHEEL_TORQUES, self._on_torques, rel)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.diag_pub: Any = None
        if f['diagnostics_period'] > 0.0:
            self.diag_pub = rq.create_publisher(self, DiagnosticArray, ifc.DIAGNOSTICS,
                                                ifc.QOS_DIAGNOSTICS)
            self.diag_timer = self.create_timer(f['diagnostics_period'],
                                                self.publish_diagnostics, clock=wall)
        rq.unused_overrides(self)
        if self.lockstep:
            self.timer = self.create_timer(0.02, self._lockstep_poll, clock=wall)
        elif self.publish_clock:
            rtf = f['real_time_factor']
            period = self.dt / rtf if rtf > 0.0 else 1e-4
            self.timer = self.create_timer(period, self._tick, clock=wall)
        else:
            self.timer = self.create_timer(self.dt, self._tick)
        self.get_logger().info(
            f'sim_robot: {"velocity" if self.velocity_mode else "torque"} mode, dt={self.dt} s, '
            f'lockstep={self.lockstep}, publish_clock={self.publish_clock}')

    # time -------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Return the simulation time t_k = k dt [s] (also the disturbance's time)."""
        return self.k * self.dt

    def _stamp_ns(self) -> int:
        if self.publish_clock or self.lockstep:
            return cv.sec_to_ns(self.sim_time())
        return self.get_clock().now().nanoseconds

    # inputs -----------------------------------------------------------------------------
    def _on_torques(self, msg: Float64MultiArray) -> None:
        try:
            cmd = cv.msg_to_torques(msg, self.joint_order)
        except ValueError as exc:
            self.get_logger().warning(f'wheel_torques ignored: {exc}')
            return
        self._accept(cmd, cv.command_stamp(msg), cv.command_brake(msg))

    def _on_cmd_vel(self, msg: Twist | TwistStamped) -> None:
        self._accept(cv.twist_to_velocity(msg), cv.command_stamp(msg))

    def _accept(self, cmd: tuple[float, float], stamp: int | None, brake: bool = False) -> None:
        if not all(math.isfinite(c) for c in cmd):
            self.get_logger().warning(f'non-finite command ignored: {cmd}',
                                      throttle_duration_sec=1.0)
            return
        if any(abs(c) > _ABSURD for c in cmd):
            # no drive delivers this; integrating it would overflow the state
            self.get_logger().warning(f'absurd command ignored (|value| > {_ABSURD:g}): {cmd}',
                                      throttle_duration_sec=1.0)
            return
        if brake and not self.brake and not self.lockstep:
            self.get_logger().warning('brake command: braking to rest')
        self.brake = brake
        self.last_cmd_wall = time.monotonic()
        if self.lockstep:
            if not self.awaiting:
                return  # not an answer to an odometry message
            if stamp is not None and stamp != self._stamp_ns():
                return  # answers an earlier odometry (a resent one)
            self.cmd = cmd
            self.awaiting = False
            self._advance()
            return
        self.cmd = cmd
        self.cmd_time_ns = self._stamp_ns()

    # stepping ---------------------------------------------------------------------------
    def _accel(self) -> tuple[float, float, bool]:
        """Accelerations [m/s^2, rad/s^2] the input asks for, and whether the robot is stopped."""
        f = self.pm.flat
        timeout = f['command_timeout']
        stale = self.cmd is None or self.brake
        if not stale and not self.lockstep and timeout > 0.0 and self.cmd_time_ns is not None:
            stale = (self._stamp_ns() - self.cmd_time_ns) > cv.sec_to_ns(timeout)
        v, w = self.x[3], self.x[4]
        if stale or self.velocity_mode:
            vc, wc = (0.0, 0.0) if stale or self.cmd is None else self.cmd
            tc = max(f['velocity.time_constant'], self.dt)
            vdot = _clip((vc - v) / tc, f['velocity.vdot_max'])
            wdot = _clip((wc - w) / tc, f['velocity.wdot_max'])
            return vdot, wdot, stale
        assert self.cmd is not None
        vdot, wdot = accel_from_torque(self.cmd[0], self.cmd[1], self.robot)
        return vdot, wdot, False

    def _integrate(self) -> None:
        vdot, wdot, stopped = self._accel()
        if stopped and not self.stopped_reported and self.cmd is not None and not self.brake:
            self.get_logger().warning('command timeout: braking to rest')
        self.stopped_reported = stopped
        f1, f2 = (0.0, 0.0) if stopped else self.dist.at(self.sim_time())
        self.x = step(self.x, (vdot - f1, wdot - f2), self.dt)
        self.k += 1

    def _publish(self) -> None:
        self.last_publish = time.monotonic()
        stamp = self._stamp_ns()
        if self.clock_pub is not None:
            self.clock_pub.publish(cv.clock_msg(stamp))
        f = self.pm.flat
        try:
            msg = cv.state_to_odom(self.x, stamp, f['frame_id'], f['child_frame_id'],
                                   f['pose_variance'], f['twist_variance'])
        except cv.NonFiniteError as exc:
            self.get_logger().error(f'odometry not published: {exc}', throttle_duration_sec=1.0)
            return
        self.odom_pub.publish(msg)
        self.odom_rate.tick(self.last_publish)

    def publish_diagnostics(self) -> None:
        """Publish the simulation's health on ``/diagnostics`` (state, command age, rate)."""
        if self.diag_pub is None:
            return
        wall = time.monotonic()
        if self.finished:
            text = 'finished'
        elif not self.started:
            text = 'waiting for subscribers'
        elif self.cmd is None:
            text = 'waiting for commands'
        elif self.brake or self.stopped_reported:
            text = 'braking'
        else:
            text = 'running'
        f = self.pm.flat
        ages = {'command': None if self.last_cmd_wall is None else wall - self.last_cmd_wall}
        timeout = f['command_timeout']
        if self.lockstep or timeout <= 0.0 or self.brake or text == 'finished':
            lim = dg.DiagnosticLimits(input_warn_age=1e6, input_error_age=1e6)
        else:
            lim = dg.DiagnosticLimits(input_warn_age=min(0.1, timeout), input_error_age=timeout)
        nominal: float | None = None
        if not self.lockstep and text != 'finished' and self.started:
            rtf = f['real_time_factor']
            if not self.publish_clock:
                nominal = 1.0 / self.dt
            elif rtf > 0.0:
                nominal = rtf / self.dt
        rate = self.odom_rate.rate(wall) if nominal is not None else None
        st = dg.loop_status(
            f'{self.get_fully_qualified_name()}: simulation', self.get_namespace().strip('/')
            or 'sim_robot', text, ages, rate=rate,
            nominal_rate=nominal if rate is not None else None, limits=lim,
            extra={'steps': str(self.k), 'sim time': f'{self.sim_time():.3f} s'})
        self.diag_pub.publish(dg.diagnostic_array(self.get_clock().now().to_msg(), [st]))

    def _at_end(self) -> bool:
        md = self.pm.flat['max_duration']
        if md > 0.0 and self.k >= int(round(md / self.dt)):
            if not self.finished:
                self.finished = True
                self.get_logger().info(f'max_duration {md} s reached after {self.k} steps')
            return True
        return False

    def _tick(self) -> None:
        """Free-running step (no lockstep)."""
        if not self.started:
            # time starts once the odometry reaches its readers (as the writer sees them):
            # a reader that matched late would miss the start of the run
            if self.odom_pub.get_subscription_count() < self.pm.flat['start_subscribers']:
                return
            self.started = True
            self._publish()
            return
        if self._at_end():
            return
        self._integrate()
        self._publish()

    def _lockstep_poll(self) -> None:
        """Lockstep start (once every subscriber matched) and resend of an unanswered odometry."""
        if self.started:
            resend = self.pm.flat['lockstep_resend']
            if (self.awaiting and resend > 0.0
                    and time.monotonic() - self.last_publish > resend):
                self.get_logger().warning(
                    f'lockstep: no command for t={self.sim_time():.3f} s after {resend} s; '
                    'resending the odometry')
                self._publish()
            return
        need = self.pm.flat['lockstep_subscribers']
        if self.odom_pub.get_subscription_count() < need or self.cmd_sub.get_publisher_count() < 1:
            return
        self.started = True
        self.awaiting = True
        self._publish()

    def _advance(self) -> None:
        """Lockstep: apply the command that answered odom k, publish odom k+1."""
        if self._at_end():
            return
        self._integrate()
        if not all(math.isfinite(c) for c in self.x):
            self.get_logger().error(f'state not finite at t={self.sim_time()} s: {self.x}')
            self.finished = True
            return
        self._publish()
        self.awaiting = not self._at_end()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``sim_robot``."""
    raise SystemExit(run_node(SimRobot, 'sim_robot', args))


if __name__ == '__main__':
    main()
