"""
SMC controller node (``smc_controller``).

Subscribes to ``odom`` and ``reference``; on the arrival of each odometry
message (``trigger: odom``, the default) or at a fixed rate (``trigger:
timer``, a timer at ``dt``) it runs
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
lockstep run equals the offline simulation (``trigger`` is then unused).

With ``trigger: odom`` the staleness watchdog runs on its own, slower
steady-clock timer (``max(dt, _WAIT_PERIOD / 2)``): when the odometry stops,
no step runs, and the watchdog publishes the status and a stop.

Fail-safe behaviour (``docs/faults.md``; logic in ``ros/safety.py``): every
received message is validated (``ros/conversions.py``) and a bad one is
rejected and counted; an input older than ``odom_timeout`` /
``reference_timeout`` (wall time) or rejected, and a backward jump of the
clock (which re-initialises the controller), make it command a stop (zero
velocity, or zero torque with the brake flag) and report it in
``controller_state.status``, logging once per event. While it waits for its
inputs it publishes ``controller_state`` with status 1 (and, outside
lockstep, a stop). On SIGINT / SIGTERM it publishes a final stop.
"""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from smc_tracker.core.config import controller_params_from
from smc_tracker.core.controllers import (advance_memory, Command, control, ControllerParams,
                                          initial_memory)
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.references import Reference
from smc_tracker.ros import conversions as cv
from smc_tracker.ros import safety
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import ParameterManager
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['SmcController', 'main']

STATUS_TRACKING = cv.STATUS_TRACKING
_BUFFER = 200  # lockstep: references kept by stamp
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
        self.outbox: list[tuple[Any, Float64MultiArray]] = []
        self.steps = 0
        self.rejected = 0                              # input messages rejected so far
        self.last_command: Any = None
        self.status_latch = safety.EventLatch()
        self.clock_watch = safety.ClockWatch()
        self.last_tick_wall = -1e9                      # [s] monotonic, last control tick
        self.last_wait_state = 0.0                      # [s] monotonic
        self._reset_state()
        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        if self.cmd_vel_mode:
            self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                                 'cmd_vel', rel)
        else:
            self.cmd_pub = self.create_publisher(Float64MultiArray, 'wheel_torques', rel)
        self.state_pub = self.create_publisher(Float64MultiArray, 'controller_state', rel)
        self.create_subscription(Odometry, 'odom', self._on_odom, rel)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference, rel)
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
            f'trigger={self.trigger}, '
            f'odom_timeout={f["odom_timeout"]} s, reference_timeout={f["reference_timeout"]} s')

    def _reset_state(self) -> None:
        """Forget inputs and controller memory (start, clock reset)."""
        self.memory: float | None = None               # [m] aim-point offset d
        self.v_cmd: float | None = None                # [m/s] cmd_vel integrator
        self.w_cmd = 0.0                               # [rad/s]
        self.odom: tuple[int, tuple[float, ...]] | None = None
        self.ref: tuple[int, Reference] | None = None
        self.refs: dict[int, Reference] = {}           # lockstep buffer, by stamp [ns]
        self.odoms: list[tuple[int, tuple[float, ...]]] = []  # lockstep: unanswered
        self.last_answered: int | None = None
        self.odom_guard = safety.StampGuard()
        self.ref_guard = safety.StampGuard()
        self.odom_fresh = safety.Freshness()
        self.ref_fresh = safety.Freshness()
        self.odom_rejected = False                     # the latest odometry was rejected
        self.ref_rejected = False

    def _on_params(self, prm: ControllerParams) -> None:
        self.get_logger().info(f'controller now {prm.controller}/{prm.law}, k1={prm.k1}, '
                               f'k2={prm.k2}, p={prm.p}')

    # inputs -----------------------------------------------------------------------------
    def _reject(self, what: str, reason: str) -> None:
        """Count a rejected message; log the first of each run of rejections of an input."""
        self.rejected += 1
        first = not (self.odom_rejected if what == 'odom' else self.ref_rejected)
        if what == 'odom':
            self.odom_rejected = True
        else:
            self.ref_rejected = True
        if first:
            self.get_logger().warning(f'{what} rejected ({self.rejected} so far): {reason}')

    def _on_odom(self, msg: Odometry) -> None:
        try:
            stamp, state = cv.odom_to_state(msg)
        except ValueError as exc:
            self._reject('odom', str(exc))
            if self.odom_triggered:
                self._tick()  # the stop for a rejected input, now
            return
        if self.lockstep:
            if self.last_answered is not None and stamp <= self.last_answered:
                if stamp == self.last_answered and self.last_command is not None:
                    self.cmd_pub.publish(self.last_command)  # the robot resent: answer again
                return
        if not self.odom_guard.accept(stamp):
            self._reject('odom', f'stamp {stamp} ns before the last one '
                                 f'({self.odom_guard.last} ns)')
            if self.odom_triggered:
                self._tick()
            return
        self.odom_rejected = False
        self.odom = (stamp, state)
        self.odom_fresh.note(time.monotonic())
        if self.lockstep:
            self.odoms.append((stamp, state))
            self._lockstep_try()
        elif self.odom_triggered:
            self._tick()

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = cv.msg_to_reference(msg)
        except ValueError as exc:
            self._reject('reference', str(exc))
            return
        if self.lockstep and self.last_answered is not None and stamp <= self.last_answered:
            return
        if not self.ref_guard.accept(stamp):
            self._reject('reference', f'stamp {stamp} ns before the last one '
                                      f'({self.ref_guard.last} ns)')
            return
        self.ref_rejected = False
        self.ref = (stamp, ref)
        self.ref_fresh.note(time.monotonic())
        if self.lockstep:
            self.refs[stamp] = ref
            if len(self.refs) > _BUFFER:
                for s in sorted(self.refs)[:len(self.refs) - _BUFFER]:
                    del self.refs[s]
            self._lockstep_try()

    # control ----------------------------------------------------------------------------
    def _report(self, status: int, detail: str = '') -> None:
        """Log a status change once (not every period)."""
        if self.status_latch.enter(status):
            text = safety.STATUS_TEXT.get(status, str(status))
            log = self.get_logger()
            if status == cv.STATUS_TRACKING:
                log.info(f'status {status}: {text}')
            elif status == cv.STATUS_WAITING:
                log.info(f'status {status}: {text}{detail}')
            else:
                log.warning(f'status {status}: {text}{detail}; commanding a stop')

    def stop_command(self, stamp: int) -> Any:
        """Return the stop command: zero velocity, or zero torque with the brake flag."""
        if self.cmd_vel_mode:
            self.v_cmd, self.w_cmd = None, 0.0
            return (cv.velocity_to_twist_stamped(0.0, 0.0, stamp, self.pm.flat['frame_id'])
                    if self.stamped else cv.velocity_to_twist(0.0, 0.0))
        return cv.torques_to_msg(0.0, 0.0, self.joint_order, stamp, brake=True)

    def publish_stop(self, status: int, detail: str = '') -> None:
        """Publish a stop command and its controller_state (status ``status``)."""
        now = max(0, self.get_clock().now().nanoseconds)
        self._report(status, detail)
        self.cmd_pub.publish(self.stop_command(now))
        self.state_pub.publish(cv.stop_state_msg(cv.ns_to_sec(now), status, self.rejected))

    def compute(self, stamp: int, state: tuple[float, ...], ref: Reference) -> Command:
        """One control step on (odometry, reference); publishes the command and the state."""
        prm = self.pm.value
        memory = initial_memory(ref, prm) if self.memory is None else self.memory
        cmd = control(state, ref, memory, prm, SCALAR)
        try:
            if self.cmd_vel_mode:
                v0, w0 = (state[3], state[4]) if self.v_cmd is None else (self.v_cmd,
                                                                          self.w_cmd)
                lim = prm.limits
                v = v0 + cmd.vdot * self.dt
                w = w0 + cmd.wdot * self.dt
                if lim.v_max > 0.0:
                    v = min(max(v, -lim.v_max), lim.v_max)
                if lim.w_max > 0.0:
                    w = min(max(w, -lim.w_max), lim.w_max)
                out: Any = (cv.velocity_to_twist_stamped(v, w, stamp, self.pm.flat['frame_id'])
                            if self.stamped else cv.velocity_to_twist(v, w))
            else:
                out = cv.torques_to_msg(cmd.tau_r, cmd.tau_l, self.joint_order, stamp)
            state_msg = cv.controller_state_msg(cv.ns_to_sec(stamp), cmd, STATUS_TRACKING,
                                                False, self.rejected)
        except cv.NonFiniteError as exc:
            # keep the old memory / integrator: the step did not happen
            self._report(cv.STATUS_NOT_FINITE, f': {exc}')
            out = self.stop_command(stamp)
            state_msg = cv.stop_state_msg(cv.ns_to_sec(stamp), cv.STATUS_NOT_FINITE,
                                          self.rejected)
        else:
            self._report(STATUS_TRACKING)
            self.memory = advance_memory(memory, cmd, self.dt)
            if self.cmd_vel_mode:
                self.v_cmd, self.w_cmd = v, w
        self.steps += 1
        self.last_command = out
        self.outbox.append((out, state_msg))
        self._flush()
        return cmd

    def _flush(self) -> None:
        """Publish queued commands once the command topic has a subscriber (lockstep start)."""
        if self.lockstep and not self.outbox and self.steps == 0:
            now = time.monotonic()
            if now - self.last_wait_state >= _WAIT_PERIOD:  # alive, waiting for inputs
                self.last_wait_state = now
                self._report(cv.STATUS_WAITING)
                self.state_pub.publish(cv.controller_state_msg(
                    cv.ns_to_sec(max(0, self.get_clock().now().nanoseconds)), None,
                    cv.STATUS_WAITING, False, self.rejected))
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

    def _safety_status(self) -> tuple[int, str]:
        f = self.pm.flat
        wall = time.monotonic()
        status = safety.decide_status(
            self.odom is not None, self.ref is not None,
            self.odom_fresh.stale(wall, f['odom_timeout']),
            self.ref_fresh.stale(wall, f['reference_timeout']),
            self.odom_rejected or self.ref_rejected)
        detail = ''
        if status == cv.STATUS_ODOM_STALE:
            detail = f': no valid odometry for more than {f["odom_timeout"]} s'
        elif status == cv.STATUS_REFERENCE_STALE:
            detail = f': no valid reference for more than {f["reference_timeout"]} s'
        elif status == cv.STATUS_WAITING:
            missing = [n for n, v in (('odom', self.odom), ('reference', self.ref)) if v is None]
            detail = f' ({", ".join(missing)})'
        return status, detail

    def _tick(self) -> None:
        """Step on the latest odometry and reference, or a stop (timer tick or odom arrival)."""
        self.last_tick_wall = time.monotonic()
        now = self.get_clock().now().nanoseconds
        if self.clock_watch.update(now):
            self.publish_stop(cv.STATUS_CLOCK_RESET, f': clock went back to {now * 1e-9:.3f} s; '
                                                     're-initialising')
            self._reset_state()
            return
        status, detail = self._safety_status()
        if status != STATUS_TRACKING:
            self.publish_stop(status, detail)
            return
        assert self.odom is not None and self.ref is not None
        stamp, state = self.odom
        self.compute(stamp, state, self.ref[1])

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
        status, detail = self._safety_status()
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
