"""
The rclpy node around a robot loop: messages in, the loop's records out.

:class:`RobotNodeBase` is what ``sim_robot`` (:mod:`smc_tracker.ros.robot_node`)
and ``physical_robot`` (:mod:`smc_tracker.ros.physical_robot_node`) do alike
around their :class:`~smc_tracker.ros.robot_protocol.RobotProtocol` loop: the
parameters, the ``odom`` publisher (and ``/clock`` with ``publish_clock``),
the command subscription (``wheel_torques`` read from the raw bytes, or
``cmd_vel``), the timers (lockstep start and resend, or the free-running
step paced on the wall clock or the node's clock), the serialized odometry
after every step and ``/diagnostics``. A subclass adds the publishers and
messages its robot has besides (:meth:`RobotNodeBase._more_publishers`,
:meth:`RobotNodeBase._before_odometry`).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Generic, Mapping, Sequence, TypeVar

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from smc_tracker import interface as ifc
from smc_tracker.ros import diagnostics as dg
from smc_tracker.ros import qos as rq
from smc_tracker.ros.declaring import declaring
from smc_tracker.ros.fastpath import now_ns
from smc_tracker.ros.node_main import log_lines
from smc_tracker.ros.params import ParameterManager
from smc_tracker.ros.robot_protocol import RobotProtocol, StampedState
from smc_tracker.wire import cdr, decode, encode, outgoing, received
from std_msgs.msg import Float64MultiArray

__all__ = ['RobotNodeBase']

LoopT = TypeVar('LoopT', bound=RobotProtocol[Any])


class RobotNodeBase(Node, Generic[LoopT]):
    """A robot node: its loop's decisions, published (odometry, /clock, diagnostics)."""

    def __init__(self, name: str, make_loop: Callable[[Mapping[str, Any]], LoopT],
                 **kwargs: Any) -> None:
        """Create the node ``name`` on the loop ``make_loop`` builds; ``kwargs`` go to ``Node``."""
        super().__init__(name, **kwargs)
        self._hardware_id = name          # the diagnostics' hardware id outside a namespace
        self.pm: ParameterManager[dict[str, Any]] = ParameterManager(
            self, name, dict, cli_args=kwargs.get('cli_args'))
        f = self.pm.flat
        self.loop: LoopT = make_loop(f)
        self.dt: float = f['dt']                        # [s]
        self.velocity_mode = self.loop.cfg.velocity_mode
        self.lockstep: bool = f['lockstep']
        self.publish_clock: bool = f['publish_clock']
        self.joint_order = tuple(f['joint_order'])
        self.odom_rate = dg.RateMeter(1.0)
        rel = ifc.QOS_INPUT
        # in lockstep the loop runs as fast as the controller answers: a deeper history
        # keeps every odometry message for a slower reader (recorder, test probe)
        odom_qos = ifc.qos_stream(bool(f['lockstep']))
        with declaring(self.pm):   # the qos_overrides.* parameters
            self.odom_pub = rq.create_publisher(self, Odometry, ifc.ODOM, odom_qos)
            self._more_publishers(odom_qos)
            self.clock_pub = None
            if self.publish_clock:
                self.clock_pub = rq.create_publisher(self, ClockMsg, ifc.CLOCK, ifc.QOS_CLOCK)
            if self.velocity_mode:
                mtype: Any = TwistStamped if f['cmd_vel_type'] == 'stamped' else Twist
                self.cmd_sub = rq.create_subscription(self, mtype, ifc.CMD_VEL,
                                                      self._on_cmd_vel, rel)
            else:
                # raw: read from the bytes (wire.received.torques_from_cdr), no message object
                self.cmd_sub = rq.create_subscription(self, Float64MultiArray,
                                                      ifc.WHEEL_TORQUES, self._on_torques, rel,
                                                      raw=True)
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
            f'{name}: {"velocity" if self.velocity_mode else "torque"} mode, dt={self.dt} s, '
            f'lockstep={self.lockstep}, publish_clock={self.publish_clock}')

    # what a subclass adds ---------------------------------------------------------------
    def _more_publishers(self, odom_qos: Any) -> None:
        """Create the robot's publishers besides ``odom`` (``odom_qos``: the odometry's QoS)."""

    def _before_odometry(self, out: Any) -> Sequence[tuple[Any, bytes]]:
        """Return (publisher, serialized message) to publish before the odometry of ``out``."""
        return ()

    # time -------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Return the simulation time t_k = k dt [s]."""
        return self.loop.sim_time()

    def _now(self) -> int:
        return now_ns(self.get_clock())

    def _drain_log(self) -> None:
        if not self.loop.log:   # the usual step: nothing to log
            return
        log_lines(self.get_logger(), self.loop.log)

    # inputs -----------------------------------------------------------------------------
    def _on_torques(self, msg: bytes) -> None:
        try:   # a raw subscription: the serialized message
            cmd, stamp, brake = received.torques_from_cdr(msg, self.joint_order)
        except ValueError as exc:
            self.get_logger().warning(f'wheel_torques ignored: {exc}')
            return
        self._accept(cmd, stamp, brake)

    def _on_cmd_vel(self, msg: Twist | TwistStamped) -> None:
        self._accept(decode.twist_to_velocity(msg), decode.command_stamp(msg))

    def _accept(self, cmd: tuple[float, float], stamp: int | None, brake: bool = False) -> None:
        out = self.loop.on_command(cmd, stamp, self._now(), time.monotonic(), brake)
        self._drain_log()
        self._publish(out)

    # output -----------------------------------------------------------------------------
    def _publish(self, out: StampedState | None) -> None:
        if out is None:
            return
        if self.clock_pub is not None:
            self.clock_pub.publish(encode.clock_msg(out.stamp))
        f = self.pm.flat
        try:   # serialized: no message object, no rclpy conversion (the fleet's cost)
            msg = cdr.odom_cdr(out.state, out.stamp, f['frame_id'], f['child_frame_id'],
                               f['pose_variance'], f['twist_variance'])
            before = self._before_odometry(out)
        except outgoing.NonFiniteError as exc:
            self.get_logger().error(f'odometry not published: {exc}', throttle_duration_sec=1.0)
            return
        for pub, data in before:
            pub.publish(data)
        self.odom_pub.publish(msg)
        self.odom_rate.tick(time.monotonic())

    def publish_diagnostics(self) -> None:
        """Publish the simulation's health on ``/diagnostics`` (state, command age, rate)."""
        if self.diag_pub is None:
            return
        wall = time.monotonic()
        loop = self.loop
        text = loop.state_text()
        f = self.pm.flat
        ages = {'command': None if loop.last_cmd_wall is None else wall - loop.last_cmd_wall}
        timeout = f['command_timeout']
        if self.lockstep or timeout <= 0.0 or loop.brake or text == 'finished':
            lim = dg.DiagnosticLimits(input_warn_age=1e6, input_error_age=1e6)
        else:
            lim = dg.DiagnosticLimits(input_warn_age=min(0.1, timeout), input_error_age=timeout)
        nominal: float | None = None
        if not self.lockstep and text != 'finished' and loop.started:
            rtf = f['real_time_factor']
            if not self.publish_clock:
                nominal = 1.0 / self.dt
            elif rtf > 0.0:
                nominal = rtf / self.dt
        rate = self.odom_rate.rate(wall) if nominal is not None else None
        st = dg.loop_status(
            f'{self.get_fully_qualified_name()}: simulation', self.get_namespace().strip('/')
            or self._hardware_id, text, ages, rate=rate,
            nominal_rate=nominal if rate is not None else None, limits=lim,
            extra={'steps': str(loop.k), 'sim time': f'{loop.sim_time():.3f} s'})
        self.diag_pub.publish(dg.diagnostic_array(self.get_clock().now().to_msg(), [st]))

    # timers -----------------------------------------------------------------------------
    def _tick(self) -> None:
        """Free-running step (no lockstep)."""
        if not self.loop.started:
            # time starts once the odometry reaches its readers (as the writer sees them):
            # a reader that matched late would miss the start of the run
            if self.odom_pub.get_subscription_count() < self.pm.flat['start_subscribers']:
                return
            self._publish(self.loop.start(self._now(), time.monotonic()))
            return
        out = self.loop.step(self._now(), time.monotonic())
        self._drain_log()
        self._publish(out)

    def _lockstep_poll(self) -> None:
        """Lockstep start (once every subscriber matched) and resend of an unanswered odometry."""
        if self.loop.started:
            out = self.loop.resend(self._now(), time.monotonic())
            self._drain_log()
            self._publish(out)
            return
        need = self.pm.flat['lockstep_subscribers']
        if self.odom_pub.get_subscription_count() < need or self.cmd_sub.get_publisher_count() < 1:
            return
        self._publish(self.loop.start(self._now(), time.monotonic()))
