"""
SMC controller node (``smc_controller``).

Subscribes to ``odom`` and ``reference``; at a fixed rate (``dt``) it runs
:func:`smc_tracker.core.controllers.control` (float backend) on the latest
odometry and reference, advances the aim-point memory
(:func:`~smc_tracker.core.controllers.advance_memory`) and publishes either
``wheel_torques`` (computed torque (9), in ``joint_order``) or ``cmd_vel``
(the accelerations (vdot, wdot) integrated into velocity commands, clipped to
``limits.v_max`` / ``limits.w_max``), plus ``controller_state`` every step.

Controller type, reaching law, gains, limits and the robot model can be set
at run time; an invalid set is refused with a reason (see ``ros/params.py``).

With ``lockstep`` it computes exactly once per odometry stamp, with the
reference of the same stamp (buffered by stamp), so that the robot's
lockstep run equals the offline simulation.
"""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from smc_tracker.core.config import controller_params_from
from smc_tracker.core.controllers import (advance_memory, Command, control, ControllerParams,
                                          initial_memory)
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.references import Reference
from smc_tracker.ros import conversions as cv
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['SmcController', 'main']

STATUS_TRACKING = 0
_BUFFER = 200  # lockstep: references kept by stamp


class SmcController(Node):
    """Approach-angle SMC (or a baseline) closing the loop over topics."""

    def __init__(self) -> None:
        super().__init__('smc_controller')
        self.pm: ParameterManager[ControllerParams] = ParameterManager(
            self, 'smc_controller', controller_params_from, self._on_params)
        f = self.pm.flat
        self.dt: float = f['dt']                       # [s]
        self.lockstep: bool = f['lockstep']
        self.cmd_vel_mode = f['output_mode'] == 'cmd_vel'
        self.stamped = f['cmd_vel_type'] == 'stamped'
        self.joint_order = tuple(f['joint_order'])
        self.memory: float | None = None               # [m] aim-point offset d
        self.v_cmd: float | None = None                # [m/s] cmd_vel integrator
        self.w_cmd = 0.0                               # [rad/s]
        self.odom: tuple[int, tuple[float, ...]] | None = None
        self.ref: tuple[int, Reference] | None = None
        self.refs: dict[int, Reference] = {}           # lockstep buffer, by stamp [ns]
        self.odoms: list[tuple[int, tuple[float, ...]]] = []  # lockstep: unanswered
        self.last_answered: int | None = None
        self.outbox: list[tuple[Any, Float64MultiArray]] = []
        self.steps = 0
        self.last_command: Any = None
        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        if self.cmd_vel_mode:
            self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                                 'cmd_vel', rel)
        else:
            self.cmd_pub = self.create_publisher(Float64MultiArray, 'wheel_torques', rel)
        self.state_pub = self.create_publisher(Float64MultiArray, 'controller_state', rel)
        self.create_subscription(Odometry, 'odom', self._on_odom, rel)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference, rel)
        if self.lockstep:
            self.timer = self.create_timer(0.02, self._flush,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.timer = self.create_timer(self.dt, self._tick)
        p = self.pm.value
        self.get_logger().info(
            f'smc_controller: {p.controller}/{p.law}, dt={self.dt} s, output '
            f'{"cmd_vel" if self.cmd_vel_mode else "wheel_torques"}, lockstep={self.lockstep}')

    def _on_params(self, prm: ControllerParams) -> None:
        self.get_logger().info(f'controller now {prm.controller}/{prm.law}, k1={prm.k1}, '
                               f'k2={prm.k2}, p={prm.p}')

    # inputs -----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        stamp, state = cv.odom_to_state(msg)
        self.odom = (stamp, state)
        if self.lockstep:
            if self.last_answered is not None and stamp <= self.last_answered:
                if stamp == self.last_answered and self.last_command is not None:
                    self.cmd_pub.publish(self.last_command)  # the robot resent: answer again
                return
            self.odoms.append((stamp, state))
            self._lockstep_try()

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = cv.msg_to_reference(msg)
        except ValueError as exc:
            self.get_logger().warning(f'reference ignored: {exc}')
            return
        self.ref = (stamp, ref)
        if self.lockstep:
            if self.last_answered is not None and stamp <= self.last_answered:
                return
            self.refs[stamp] = ref
            if len(self.refs) > _BUFFER:
                for s in sorted(self.refs)[:len(self.refs) - _BUFFER]:
                    del self.refs[s]
            self._lockstep_try()

    # control ----------------------------------------------------------------------------
    def compute(self, stamp: int, state: tuple[float, ...], ref: Reference) -> Command:
        """One control step on (odometry, reference); publishes the command and the state."""
        prm = self.pm.value
        if self.memory is None:
            self.memory = initial_memory(ref, prm)
        cmd = control(state, ref, self.memory, prm, SCALAR)
        self.memory = advance_memory(self.memory, cmd, self.dt)
        self.steps += 1
        if self.cmd_vel_mode:
            if self.v_cmd is None:
                self.v_cmd, self.w_cmd = state[3], state[4]
            lim = prm.limits
            v = self.v_cmd + cmd.vdot * self.dt
            w = self.w_cmd + cmd.wdot * self.dt
            if lim.v_max > 0.0:
                v = min(max(v, -lim.v_max), lim.v_max)
            if lim.w_max > 0.0:
                w = min(max(w, -lim.w_max), lim.w_max)
            self.v_cmd, self.w_cmd = v, w
            out: Any = (cv.velocity_to_twist_stamped(v, w, stamp, self.pm.flat['frame_id'])
                        if self.stamped else cv.velocity_to_twist(v, w))
        else:
            out = cv.torques_to_msg(cmd.tau_r, cmd.tau_l, self.joint_order, stamp)
        state_msg = cv.controller_state_msg(cv.ns_to_sec(stamp), cmd, STATUS_TRACKING)
        self.last_command = out
        self.outbox.append((out, state_msg))
        self._flush()
        return cmd

    def _flush(self) -> None:
        """Publish queued commands once the command topic has a subscriber (lockstep start)."""
        if self.lockstep and self.outbox and self.cmd_pub.get_subscription_count() < 1:
            return
        for out, state_msg in self.outbox:
            self.cmd_pub.publish(out)
            self.state_pub.publish(state_msg)
        self.outbox.clear()

    def _lockstep_try(self) -> None:
        while self.odoms:
            stamp, state = self.odoms[0]
            ref = self.refs.get(stamp)
            if ref is None:
                return
            self.odoms.pop(0)
            self.last_answered = stamp
            self.compute(stamp, state, ref)
            for s in [s for s in self.refs if s <= stamp]:
                del self.refs[s]

    def _tick(self) -> None:
        """Fixed-rate step on the latest odometry and reference."""
        if self.odom is None or self.ref is None:
            return
        stamp, state = self.odom
        timeout = self.pm.flat['odom_timeout']
        now = self.get_clock().now().nanoseconds
        if timeout > 0.0 and now - stamp > cv.sec_to_ns(timeout):
            return  # stale odometry: let the robot's command timeout stop it
        self.compute(stamp, state, self.ref[1])


def main(args: list[str] | None = None) -> None:
    """Entry point of ``smc_controller``."""
    raise SystemExit(run_node(SmcController, 'smc_controller', args))


if __name__ == '__main__':
    main()
