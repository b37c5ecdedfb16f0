"""
Messages <-> core types: the only module that touches message fields.

Nodes convert a message to core types here, call the core, and convert the
result back here (``docs/interfaces.md`` gives the layouts). Times travel as
integer nanoseconds (``builtin_interfaces/Time`` is sec + nanosec) so that a
stamp can be a dictionary key; the yaw goes through a quaternion with
:func:`~smc_tracker.core.model.yaw_to_quat` / :func:`~smc_tracker.core.model.quat_to_yaw`
in both directions, the same conversion the offline lockstep twin applies.

Received messages are checked here (:mod:`smc_tracker.ros.safety`): a
non-finite or absurd field, a non-unit quaternion or a negative stamp raises
:class:`~smc_tracker.ros.safety.InputError`. Every outgoing message is built
here and refused (:class:`NonFiniteError`) if it would carry a non-finite
number, so no NaN leaves a node.
"""

from __future__ import annotations

import functools
import math
import struct
from typing import Any, Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from smc_tracker.core.controllers import Command
from smc_tracker.core.model import quat_to_yaw, yaw_to_quat
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory, TrajectoryError
from smc_tracker.interface import (BRAKE_LABEL, CONTROLLER_STATE, CONTROLLER_STATE_FIELDS,
                                   CONTROLLER_STATE_LABEL, NS, ns_to_sec, sec_to_ns, STAMP_LABEL,
                                   WHEEL_TORQUES)
from smc_tracker.ros import safety
from smc_tracker.ros.safety import (InputError, STATUS_CLOCK_RESET, STATUS_INPUT_REJECTED,
                                    STATUS_NOT_FINITE, STATUS_ODOM_STALE,
                                    STATUS_REFERENCE_STALE, STATUS_SHUTDOWN, STATUS_TEXT,
                                    STATUS_TRACKING, STATUS_WAITING)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

__all__ = [
    'CONTROLLER_STATE_FIELDS', 'NS', 'ns_to_time', 'time_to_ns', 'ns_to_duration',
    'duration_to_ns', 'sec_to_ns', 'ns_to_sec', 'clock_msg', 'state_to_odom', 'odom_to_state',
    'reference_to_msg', 'msg_to_reference', 'torques_to_msg', 'msg_to_torques', 'command_stamp',
    'velocity_to_twist', 'velocity_to_twist_stamped', 'twist_to_velocity',
    'controller_state_msg', 'controller_state_from_msg', 'path_msg', 'stop_state_msg',
    'command_brake', 'NonFiniteError', 'InputError', 'trajectory_to_msg', 'msg_to_trajectory',
    'path_to_poses', 'frame_of', 'TrajectoryError', 'STATUS_TRACKING', 'STATUS_WAITING',
    'trajectory_points_cdr', 'path_poses_cdr',
    'STATUS_ODOM_STALE', 'STATUS_REFERENCE_STALE', 'STATUS_INPUT_REJECTED',
    'STATUS_CLOCK_RESET', 'STATUS_SHUTDOWN', 'STATUS_NOT_FINITE', 'STATUS_TEXT',
]

_STAMP_LABEL = STAMP_LABEL
_BRAKE_LABEL = BRAKE_LABEL


class NonFiniteError(ValueError):
    """An outgoing message would carry a NaN or an infinity: it is not built."""


def _finite(what: str, *values: float) -> None:
    for i, v in enumerate(values):
        if not math.isfinite(v):
            msg = f'{what}[{i}] = {v!r} is not finite: message not published'
            raise NonFiniteError(msg)


# covariance of an unobserved axis (z, roll, pitch) of the planar odometry
_UNOBSERVED = 1e6


def ns_to_time(ns: int) -> Time:
    """Integer nanoseconds -> ``builtin_interfaces/Time``."""
    if ns < 0:
        msg = f'stamp must be >= 0 ns, got {ns!r}'
        raise ValueError(msg)
    return Time(sec=ns // NS, nanosec=ns % NS)


def time_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def ns_to_duration(ns: int) -> Duration:
    """Integer nanoseconds -> ``builtin_interfaces/Duration`` (negative allowed)."""
    sec, nsec = divmod(ns, NS)
    return Duration(sec=sec, nanosec=nsec)


def duration_to_ns(d: Duration) -> int:
    """``builtin_interfaces/Duration`` -> integer nanoseconds."""
    return int(d.sec) * NS + int(d.nanosec)


def clock_msg(ns: int) -> Clock:
    """``rosgraph_msgs/Clock`` at ``ns``."""
    return Clock(clock=ns_to_time(ns))


def _covariances(pose_variance: float, twist_variance: float) -> tuple[list[float], list[float]]:
    """Row-major 6x6 pose and twist covariances: diagonal 0, 1, 5 the variance, the rest 1e6."""
    pc = [0.0] * 36
    tc = [0.0] * 36
    for i in range(6):
        observed = i in (0, 1, 5)
        pc[7 * i] = pose_variance if observed else _UNOBSERVED
        tc[7 * i] = twist_variance if observed else _UNOBSERVED
    return pc, tc


def state_to_odom(state: Sequence[float], stamp_ns: int, frame_id: str = 'odom',
                  child_frame_id: str = 'base_link', pose_variance: float = 1e-6,
                  twist_variance: float = 1e-6) -> Odometry:
    """
    Robot state (x [m], y [m], theta [rad], v [m/s], w [rad/s]) -> ``nav_msgs/Odometry``.

    The twist is in the child (robot) frame: linear.x = v, angular.z = w. The
    covariances have ``pose_variance`` / ``twist_variance`` on the observed
    axes (x, y, yaw; vx, vy, wz) and 1e6 on the unobserved ones.
    """
    x, y, th, v, w = (float(c) for c in state)
    _finite('odom state', x, y, th, v, w, pose_variance, twist_variance)
    msg = Odometry()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    qx, qy, qz, qw = yaw_to_quat(th)
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = w
    msg.pose.covariance, msg.twist.covariance = _covariances(pose_variance, twist_variance)
    return msg


def odom_to_state(msg: Odometry) -> tuple[int, tuple[float, float, float, float, float]]:
    """
    ``nav_msgs/Odometry`` -> (stamp [ns], (x, y, theta, v, w)); yaw from the quaternion.

    Every field is checked (:func:`smc_tracker.ros.safety.check_odometry`);
    a bad one raises :class:`~smc_tracker.ros.safety.InputError`.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    tw = msg.twist.twist
    stamp = time_to_ns(msg.header.stamp)
    safety.check_odometry(stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w),
                          (tw.linear.x, tw.linear.y, tw.linear.z),
                          (tw.angular.x, tw.angular.y, tw.angular.z),
                          list(msg.pose.covariance) + list(msg.twist.covariance))
    th = quat_to_yaw(q.x, q.y, q.z, q.w)
    return stamp, (p.x, p.y, th, tw.linear.x, tw.angular.z)


def _trajectory_point(ref: Reference, time_from_start_ns: int) -> MultiDOFJointTrajectoryPoint:
    """One reference as a trajectory point: pose, (v_r, w_r), (dv_r/dt, dw_r/dt)."""
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x = float(ref.x)
    tf.translation.y = float(ref.y)
    qx, qy, qz, qw = yaw_to_quat(float(ref.theta))
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = qx, qy, qz, qw
    vel = Twist()
    vel.linear.x = float(ref.v)
    vel.angular.z = float(ref.w)
    acc = Twist()
    acc.linear.x = float(ref.a)
    acc.angular.z = float(ref.alpha)
    pt.transforms = [tf]
    pt.velocities = [vel]
    pt.accelerations = [acc]
    pt.time_from_start = ns_to_duration(time_from_start_ns)
    return pt


def reference_to_msg(ref: Reference, stamp_ns: int, time_from_start_ns: int,
                     frame_id: str = 'odom', child_frame_id: str = 'base_link'
                     ) -> MultiDOFJointTrajectory:
    """Convert a Reference to a one-point ``MultiDOFJointTrajectory`` (docs/interfaces.md)."""
    _finite('reference', *(float(c) for c in ref))
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [child_frame_id]
    msg.points = [_trajectory_point(ref, time_from_start_ns)]
    return msg


def msg_to_reference(msg: MultiDOFJointTrajectory) -> tuple[int, Reference]:
    """
    One-point ``MultiDOFJointTrajectory`` -> (stamp [ns], Reference).

    ``Reference.t`` is ``time_from_start`` [s]; missing velocities or
    accelerations count as zero. Every field is checked
    (:func:`smc_tracker.ros.safety.check_reference`): a bad one raises
    :class:`~smc_tracker.ros.safety.InputError`.
    """
    if not msg.points or not msg.points[0].transforms:
        msg_ = 'reference message needs one point with one transform'
        raise ValueError(msg_)
    pt = msg.points[0]
    tf = pt.transforms[0]
    q = tf.rotation
    v = w = a = al = 0.0
    if pt.velocities:
        v, w = pt.velocities[0].linear.x, pt.velocities[0].angular.z
    if pt.accelerations:
        a, al = pt.accelerations[0].linear.x, pt.accelerations[0].angular.z
    th = quat_to_yaw(q.x, q.y, q.z, q.w) if all(math.isfinite(c) for c in
                                                (q.x, q.y, q.z, q.w)) else math.nan
    t = ns_to_sec(duration_to_ns(pt.time_from_start))
    stamp = time_to_ns(msg.header.stamp)
    tr = tf.translation
    safety.check_reference(stamp, t, (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w), (v, w),
                           (a, al))
    return stamp, Reference(t, tr.x, tr.y, th, v, w, a, al)


def torques_to_msg(tau_r: float, tau_l: float,
                   joint_order: Sequence[str] = ('right', 'left'),
                   stamp_ns: int | None = None, brake: bool = False) -> Float64MultiArray:
    """
    Wheel torques [N m] -> ``Float64MultiArray`` in ``joint_order`` (ros2_control style).

    ``stamp_ns`` (the odometry stamp the command answers) rides in a second
    layout dimension of size 1 labelled ``stamp_ns:<int>``; consumers that read
    only ``data`` (ros2_control's forward controllers) are not affected.
    """
    by = {'right': float(tau_r), 'left': float(tau_l)}
    _finite(WHEEL_TORQUES, by['right'], by['left'])
    msg = Float64MultiArray()
    dims = [MultiArrayDimension(label=','.join(joint_order), size=2, stride=2)]
    if stamp_ns is not None:
        dims.append(MultiArrayDimension(label=f'{_STAMP_LABEL}{int(stamp_ns)}', size=1,
                                        stride=1))
    if brake:
        dims.append(MultiArrayDimension(label=_BRAKE_LABEL, size=1, stride=1))
    msg.layout.dim = dims
    msg.data = [by[j] for j in joint_order]
    return msg


def command_stamp(msg: Any) -> int | None:
    """Odometry stamp [ns] a command answers (TwistStamped header, torque layout), or None."""
    if isinstance(msg, TwistStamped):
        return time_to_ns(msg.header.stamp)
    if isinstance(msg, Float64MultiArray):
        for d in msg.layout.dim:
            if d.label.startswith(_STAMP_LABEL):
                try:
                    return int(d.label[len(_STAMP_LABEL):])
                except ValueError:
                    return None
    return None


def command_brake(msg: Any) -> bool:
    """Say whether a torque command asks for the brakes (a ``brake`` layout dimension)."""
    if isinstance(msg, Float64MultiArray):
        return any(d.label == _BRAKE_LABEL for d in msg.layout.dim)
    return False


def msg_to_torques(msg: Float64MultiArray,
                   joint_order: Sequence[str] = ('right', 'left')) -> tuple[float, float]:
    """``Float64MultiArray`` in ``joint_order`` -> (tau_R, tau_L) [N m]."""
    if len(msg.data) != 2:
        msg_ = f'wheel_torques must hold 2 values, got {len(msg.data)}'
        raise ValueError(msg_)
    by = dict(zip(joint_order, (float(msg.data[0]), float(msg.data[1]))))
    return by['right'], by['left']


def velocity_to_twist(v: float, w: float) -> Twist:
    """(v [m/s], w [rad/s]) -> ``geometry_msgs/Twist``."""
    _finite('cmd_vel', float(v), float(w))
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    return msg


def velocity_to_twist_stamped(v: float, w: float, stamp_ns: int,
                              frame_id: str = 'base_link') -> TwistStamped:
    """(v [m/s], w [rad/s]) -> ``geometry_msgs/TwistStamped``."""
    msg = TwistStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist = velocity_to_twist(v, w)
    return msg


def twist_to_velocity(msg: Twist | TwistStamped) -> tuple[float, float]:
    """``Twist`` or ``TwistStamped`` -> (v [m/s], w [rad/s])."""
    tw = msg.twist if isinstance(msg, TwistStamped) else msg
    return float(tw.linear.x), float(tw.angular.z)


def controller_state_msg(t: float, cmd: Command | None, status: int = 0, brake: bool = False,
                         rejected: int = 0, held: bool = False,
                         goal_reached: bool = False,
                         feedback: Sequence[float] | None = None) -> Float64MultiArray:
    """
    One control step -> ``controller_state`` (fields ``CONTROLLER_STATE_FIELDS``).

    ``cmd`` None (a period without a computed command: waiting, stale input,
    stop) gives zeros for the controller's signals (``direction`` +1).
    ``brake`` is 1.0 when the period commanded a stop, ``rejected`` the
    number of input messages rejected so far, ``held`` 1.0 when the robot is
    held at a resting reference (``mode`` 2; in cmd_vel mode the hold law's
    velocity targets are then commanded), ``goal_reached`` 1.0 once the trajectory's goal is
    reached (``ros/goal_checker.py``; cleared by a new trajectory), ``feedback``
    the tracking-feedback values and the speed limit's time scale
    (``ros/tracking_feedback.py``, ``ros/speed_limit.py``; None: zeros, scale 1).
    """
    data = _controller_state_data(t, cmd, status, brake, rejected, held, goal_reached,
                                  feedback)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=CONTROLLER_STATE_LABEL,
                                          size=len(CONTROLLER_STATE_FIELDS),
                                          stride=len(CONTROLLER_STATE_FIELDS))]
    msg.data = data
    return msg


def stop_state_msg(t: float, status: int, rejected: int = 0,
                   goal_reached: bool = False) -> Float64MultiArray:
    """``controller_state`` of a period that commanded a stop (no computed command)."""
    return controller_state_msg(t, None, status, True, rejected, goal_reached=goal_reached)


def controller_state_from_msg(msg: Float64MultiArray) -> dict[str, float]:
    """``controller_state`` -> {field: value}, using the labels the message carries."""
    if not msg.layout.dim:
        msg_ = 'controller_state needs layout.dim[0].label with the field names'
        raise ValueError(msg_)
    names = msg.layout.dim[0].label.split(',')
    if len(names) != len(msg.data):
        msg_ = f'controller_state has {len(names)} labels but {len(msg.data)} values'
        raise ValueError(msg_)
    return dict(zip(names, (float(v) for v in msg.data)))


def path_msg(refs: Sequence[Reference], stamp_ns: int, frame_id: str = 'odom') -> Path:
    """Convert a sampled trajectory to ``nav_msgs/Path`` (pose stamps = stamp + ref.t)."""
    msg = Path()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    poses = []
    for r in refs:
        _finite('reference_path', float(r.x), float(r.y), float(r.theta))
        ps = PoseStamped()
        ps.header.stamp = ns_to_time(stamp_ns + max(0, sec_to_ns(r.t)))
        ps.header.frame_id = frame_id
        ps.pose.position.x = float(r.x)
        ps.pose.position.y = float(r.y)
        qx, qy, qz, qw = yaw_to_quat(float(r.theta))
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        poses.append(ps)
    msg.poses = poses
    return msg


def frame_of(msg: Any) -> str:
    """``header.frame_id`` of a stamped message."""
    return str(msg.header.frame_id)


def trajectory_to_msg(traj: SampledTrajectory, stamp_ns: int, frame_id: str = 'odom',
                      child_frame_id: str = 'base_link') -> MultiDOFJointTrajectory:
    """
    Convert a whole trajectory to ``MultiDOFJointTrajectory`` (a point per point).

    ``stamp_ns`` is the absolute start [ns] (0 = start on receipt, the
    JointTrajectory convention "start now"; ``docs/interfaces.md``, "One
    start"); each point carries its pose, (v_r, w_r) in ``velocities``
    and (dv_r/dt, dw_r/dt) in ``accelerations``, as the one-point reference.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [child_frame_id]
    pts = []
    for r in traj.points:
        _finite('trajectory', *(float(c) for c in r))
        pts.append(_trajectory_point(r, sec_to_ns(r.t)))
    msg.points = pts
    return msg


def msg_to_trajectory(msg: MultiDOFJointTrajectory, max_points: int = 0
                      ) -> tuple[int, str, SampledTrajectory]:
    """
    ``MultiDOFJointTrajectory`` -> (start stamp [ns], frame_id, trajectory).

    Every point is checked: a point without a transform, a non-finite or
    absurd value, a non-unit quaternion, a ``time_from_start`` that does not
    increase, no points, or more than ``max_points`` (0 = any number) raise
    :class:`~smc_tracker.core.trajectory.TrajectoryError` naming the point
    and the field. Headings are unwrapped along the trajectory (each point's
    yaw is the nearest to its predecessor's), so interpolation never turns
    the long way round.
    """
    stamp = time_to_ns(msg.header.stamp)
    n = len(msg.points)
    if n == 0:
        text = 'trajectory is empty: no points'
        raise TrajectoryError(text)
    if max_points > 0 and n > max_points:
        text = f'trajectory has {n} points, more than max_trajectory_points = {max_points}'
        raise TrajectoryError(text)
    refs = []
    prev_th: float | None = None
    for i, pt in enumerate(msg.points):
        if not pt.transforms:
            text = f'trajectory points[{i}].transforms is empty: each point needs a pose'
            raise TrajectoryError(text)
        tf = pt.transforms[0]
        q = tf.rotation
        v = w = a = al = 0.0
        if pt.velocities:
            v, w = pt.velocities[0].linear.x, pt.velocities[0].angular.z
        if pt.accelerations:
            a, al = pt.accelerations[0].linear.x, pt.accelerations[0].angular.z
        t = ns_to_sec(duration_to_ns(pt.time_from_start))
        tr = tf.translation
        try:
            safety.check_reference(max(stamp, 0), t, (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w),
                                   (v, w), (a, al))
        except InputError as exc:
            text = f'trajectory points[{i}]: {exc}'.replace('reference.', '')
            raise TrajectoryError(text) from None
        th = quat_to_yaw(q.x, q.y, q.z, q.w)
        if prev_th is not None:
            th = prev_th + math.remainder(th - prev_th, 2.0 * math.pi)
        prev_th = th
        refs.append(Reference(t, tr.x, tr.y, th, v, w, a, al))
    return stamp, str(msg.header.frame_id), SampledTrajectory.from_points(refs, max_points)


def path_to_poses(msg: Path) -> tuple[int, str, list[tuple[float, float, float]]]:
    """
    ``nav_msgs/Path`` -> (stamp [ns], frame_id, [(x [m], y [m], yaw [rad]), ...]).

    A pose with a non-finite value or a non-unit quaternion raises
    :class:`~smc_tracker.core.trajectory.TrajectoryError` naming it; a zero
    quaternion (no orientation given, as some tools send) gives yaw NaN,
    meaning "no heading: take the direction of travel".
    """
    out = []
    for i, ps in enumerate(msg.poses):
        p, q = ps.pose.position, ps.pose.orientation
        vals = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(c) for c in vals):
            text = f'plan poses[{i}] = {vals!r} holds a non-finite value'
            raise TrajectoryError(text)
        n = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
        if n == 0.0:
            yaw = math.nan
        elif abs(n - 1.0) > safety.DEFAULT_BOUNDS.quat_tol:
            text = f'plan poses[{i}].orientation has norm {n!r}; valid: a unit quaternion'
            raise TrajectoryError(text)
        else:
            yaw = quat_to_yaw(q.x, q.y, q.z, q.w)
        out.append((float(p.x), float(p.y), yaw))
    return time_to_ns(msg.header.stamp), str(msg.header.frame_id), out


# --- serialized (CDR) forms of the per-step messages -------------------------------------
#
# The messages of every control period are built and read as their serialized bytes
# (the XCDR1 little-endian form rmw_fastrtps gives and takes; ``publish(bytes)`` and raw
# subscriptions), byte for byte what ``rclpy.serialization.serialize_message`` makes of the
# message the function of the same name above builds (``test_wire.py``). In a fleet
# process this cut the per-robot step cost: rclpy's conversion of an Odometry to Python
# alone took about 150 us (docs/performance.md, the fleet section). A received message in
# any other encoding, or one that does not parse, goes through ``deserialize_message``
# and the message functions above, so every check and error text stays theirs.

_CDR_LE = b'\x00\x01\x00\x00'   # encapsulation: CDR little endian, no options
_II = struct.Struct('<iI')      # int32 sec, uint32 nanosec (Time, Duration)
_U32 = struct.Struct('<I')
_D2 = struct.Struct('<2d')
_D7 = struct.Struct('<7d')
_D6 = struct.Struct('<6d')
_D85 = struct.Struct('<85d')    # Odometry from the pose on: 3 + 4 + 36 + 3 + 3 + 36 doubles


class _CdrWriter:
    """Little-endian CDR body writer (alignment counted from the body start, ``at``)."""

    def __init__(self, at: int = 0) -> None:
        self.parts: list[bytes] = []
        self.n = at

    def _put(self, b: bytes) -> None:
        self.parts.append(b)
        self.n += len(b)

    def align(self, a: int) -> None:
        pad = -self.n % a
        if pad:
            self._put(b'\x00' * pad)

    def u32(self, v: int) -> None:
        self.align(4)
        self._put(_U32.pack(v))

    def string(self, s: str) -> None:
        b = s.encode('utf-8') + b'\x00'
        self.u32(len(b))
        self._put(b)

    def doubles(self, vals: Sequence[float]) -> None:
        if vals:
            self.align(8)
            self._put(struct.pack(f'<{len(vals)}d', *vals))

    def value(self) -> bytes:
        return b''.join(self.parts)


def _split_time(ns: int, what: str = 'stamp') -> tuple[int, int]:
    if ns < 0:
        msg = f'{what} must be >= 0 ns, got {ns!r}'
        raise ValueError(msg)
    return divmod(int(ns), NS)


@functools.lru_cache(maxsize=256)
def _odom_blobs(frame_id: str, child_frame_id: str, pose_variance: float,
                twist_variance: float) -> tuple[bytes, bytes, bytes]:
    """Constant parts of a robot's odometry: the frames (and padding), both covariances."""
    w = _CdrWriter(8)        # after header.stamp
    w.string(frame_id)
    w.string(child_frame_id)
    w.align(8)
    frames = w.value()
    pc, tc = _covariances(pose_variance, twist_variance)
    return frames, struct.pack('<36d', *pc), struct.pack('<36d', *tc)


def odom_cdr(state: Sequence[float], stamp_ns: int, frame_id: str = 'odom',
             child_frame_id: str = 'base_link', pose_variance: float = 1e-6,
             twist_variance: float = 1e-6) -> bytes:
    """:func:`state_to_odom`, serialized (the same checks: NonFiniteError, ValueError)."""
    x, y, th, v, w = (float(c) for c in state)
    _finite('odom state', x, y, th, v, w, pose_variance, twist_variance)
    sec, nsec = _split_time(stamp_ns)
    frames, pc, tc = _odom_blobs(frame_id, child_frame_id, float(pose_variance),
                                 float(twist_variance))
    qx, qy, qz, qw = yaw_to_quat(th)
    try:
        stamp = _II.pack(sec, nsec)
    except struct.error:
        msg = f'stamp {stamp_ns!r} ns does not fit builtin_interfaces/Time'
        raise ValueError(msg) from None
    return b''.join((_CDR_LE, stamp, frames, _D7.pack(x, y, 0.0, qx, qy, qz, qw), pc,
                     _D6.pack(v, 0.0, 0.0, 0.0, 0.0, w), tc))


def _cdr_string_at(raw: bytes, o: int) -> tuple[str, int]:
    """Read a CDR string at absolute offset ``o`` (aligned to 4 from the body); new offset."""
    o += -(o - 4) % 4
    (n,) = _U32.unpack_from(raw, o)
    o += 4
    if n == 0 or o + n > len(raw) or raw[o + n - 1] != 0:
        raise struct.error('bad string')
    return raw[o:o + n - 1].decode('utf-8', 'replace'), o + n


def odom_from_cdr(raw: bytes) -> tuple[int, tuple[float, float, float, float, float], str]:
    """
    Read a serialized ``nav_msgs/Odometry``: (stamp [ns], (x, y, theta, v, w), frame_id).

    The same result and the same checks as :func:`odom_to_state` (InputError);
    only the fields read come out of the bytes, nothing is converted to Python messages.
    """
    try:
        if raw[:2] != _CDR_LE[:2] or len(raw) < 16:
            raise struct.error('not CDR little endian')
        sec, nsec = _II.unpack_from(raw, 4)
        frame, o = _cdr_string_at(raw, 12)
        _child, o = _cdr_string_at(raw, o)
        o += -(o - 4) % 8
        f = _D85.unpack_from(raw, o)
    except struct.error:
        from rclpy.serialization import deserialize_message
        try:
            msg = deserialize_message(raw, Odometry)
        except Exception as exc:  # noqa: BLE001 (any failure of the C conversion)
            text = f'odometry does not deserialize: {exc}'
            raise InputError(text) from None
        stamp, state = odom_to_state(msg)
        return stamp, state, frame_of(msg)
    stamp = sec * NS + nsec
    safety.check_odometry(stamp, f[0:3], f[3:7], f[43:46], f[46:49], f[7:43] + f[49:85])
    return stamp, (f[0], f[1], quat_to_yaw(f[3], f[4], f[5], f[6]), f[43], f[48]), frame


def _cdr_sequence_after_header(raw: bytes, string_sequences: int) -> int | None:
    """
    Return the length of the sequence that follows a Header and ``string_sequences`` string lists.

    Read from the bytes, nothing deserialized: the encapsulation, the stamp,
    the frame_id, then each ``sequence<string>`` skipped, then the count
    (uint32, aligned to 4). None when the bytes are not little-endian CDR of
    that shape (the caller then deserializes, so every check stays rclpy's).
    """
    try:
        if raw[:2] != _CDR_LE[:2] or len(raw) < 16:
            return None
        _frame, o = _cdr_string_at(raw, 12)
        for _ in range(string_sequences):
            o += -(o - 4) % 4
            (n,) = _U32.unpack_from(raw, o)
            o += 4
            if n > (len(raw) - o) // 5:     # a string takes at least 5 bytes
                return None
            for _ in range(n):
                _s, o = _cdr_string_at(raw, o)
        o += -(o - 4) % 4
        (count,) = _U32.unpack_from(raw, o)
    except struct.error:
        return None
    return int(count)


def trajectory_points_cdr(raw: bytes) -> int | None:
    """Return ``len(points)`` of a serialized ``MultiDOFJointTrajectory`` (None: not CDR)."""
    return _cdr_sequence_after_header(raw, 1)   # header, joint_names, points


def path_poses_cdr(raw: bytes) -> int | None:
    """Return ``len(poses)`` of a serialized ``nav_msgs/Path`` (None: not CDR)."""
    return _cdr_sequence_after_header(raw, 0)   # header, poses


def odom_stamp_cdr(raw: bytes) -> int | None:
    """Return ``header.stamp`` [ns] of serialized bytes that start with a Header (None: no CDR)."""
    if raw[:2] != _CDR_LE[:2] or len(raw) < 12:
        return None
    sec, nsec = _II.unpack_from(raw, 4)
    return sec * NS + nsec


def with_header_stamp_cdr(raw: bytes, stamp_ns: int) -> bytes:
    """
    Return serialized bytes that start with a Header, with ``header.stamp`` set to ``stamp_ns``.

    The message itself is not deserialized (the stamp is the first field,
    at a fixed offset): a re-announced trajectory of any size costs a copy.
    ValueError when the bytes are not little-endian CDR.
    """
    if raw[:2] != _CDR_LE[:2] or len(raw) < 12:
        msg = 'not a little-endian CDR message that starts with a Header'
        raise ValueError(msg)
    sec, nsec = divmod(int(stamp_ns), NS)
    return raw[:4] + _II.pack(sec, nsec) + raw[12:]


def _multi_array_cdr(dims: Sequence[tuple[str, int, int]], data: Sequence[float]) -> bytes:
    w = _CdrWriter()
    w.u32(len(dims))
    for label, size, stride in dims:
        w.string(label)
        w.u32(size)
        w.u32(stride)
    w.u32(0)                 # layout.data_offset
    w.u32(len(data))
    w.doubles(data)
    return _CDR_LE + w.value()


def torques_cdr(tau_r: float, tau_l: float, joint_order: Sequence[str] = ('right', 'left'),
                stamp_ns: int | None = None, brake: bool = False) -> bytes:
    """:func:`torques_to_msg`, serialized (the same checks)."""
    by = {'right': float(tau_r), 'left': float(tau_l)}
    _finite(WHEEL_TORQUES, by['right'], by['left'])
    dims = [(','.join(joint_order), 2, 2)]
    if stamp_ns is not None:
        dims.append((f'{_STAMP_LABEL}{int(stamp_ns)}', 1, 1))
    if brake:
        dims.append((_BRAKE_LABEL, 1, 1))
    return _multi_array_cdr(dims, [by[j] for j in joint_order])


def multi_array_from_cdr(raw: bytes) -> tuple[list[str], tuple[float, ...]] | None:
    """Read a serialized ``Float64MultiArray``: (its labels, data); None: it does not parse."""
    try:
        if raw[:2] != _CDR_LE[:2]:
            return None
        (nd,) = _U32.unpack_from(raw, 4)
        if nd > 64:
            return None
        o = 8
        labels = []
        for _ in range(nd):
            label, o = _cdr_string_at(raw, o)
            o += -(o - 4) % 4 + 8          # size, stride
            labels.append(label)
        o += -(o - 4) % 4 + 4              # data_offset
        (n,) = _U32.unpack_from(raw, o)
        o += 4
        if n > (len(raw) - o) // 8 + 1:
            return None
        if n:
            o += -(o - 4) % 8
        return labels, struct.unpack_from(f'<{n}d', raw, o)
    except (struct.error, IndexError):
        return None


def torques_from_cdr(raw: bytes, joint_order: Sequence[str] = ('right', 'left')
                     ) -> tuple[tuple[float, float], int | None, bool]:
    """
    Read a serialized ``wheel_torques``: ((tau_R, tau_L), answered stamp or None, brake).

    :func:`msg_to_torques`, :func:`command_stamp` and :func:`command_brake` on the
    bytes (ValueError as ``msg_to_torques``).
    """
    parsed = multi_array_from_cdr(raw)
    if parsed is None:
        from rclpy.serialization import deserialize_message
        try:
            msg = deserialize_message(raw, Float64MultiArray)
        except Exception as exc:  # noqa: BLE001 (any failure of the C conversion)
            text = f'wheel_torques does not deserialize: {exc}'
            raise ValueError(text) from None
        return msg_to_torques(msg, joint_order), command_stamp(msg), command_brake(msg)
    labels, data = parsed
    if len(data) != 2:
        msg_ = f'wheel_torques must hold 2 values, got {len(data)}'
        raise ValueError(msg_)
    by = dict(zip(joint_order, (float(data[0]), float(data[1]))))
    stamp: int | None = None
    for label in labels:
        if label.startswith(_STAMP_LABEL):
            try:
                stamp = int(label[len(_STAMP_LABEL):])
            except ValueError:
                stamp = None
            break
    return (by['right'], by['left']), stamp, any(lb == _BRAKE_LABEL for lb in labels)


_FEEDBACK = ('cross_track', 'along_track', 'heading_error', 'remaining_distance',
             'remaining_time', 'time_scale')
_NO_FEEDBACK = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def _controller_state_data(t: float, cmd: Command | None, status: int, brake: bool,
                           rejected: int, held: bool, goal_reached: bool = False,
                           feedback: Sequence[float] | None = None) -> list[float]:
    vals: dict[str, Any] = (cmd._asdict() if cmd is not None
                            else dict.fromkeys(CONTROLLER_STATE_FIELDS, 0.0))
    vals.setdefault('mode', 0.0)
    vals.setdefault('direction', 1.0)
    if cmd is None:
        vals['direction'] = 1.0
    vals['t'] = t
    vals['status'] = status
    vals['brake'] = 1.0 if brake else 0.0
    vals['rejected'] = rejected
    vals['held'] = 1.0 if held else 0.0
    vals['goal_reached'] = 1.0 if goal_reached else 0.0
    vals.update(zip(_FEEDBACK, feedback if feedback is not None else _NO_FEEDBACK))
    data = [float(vals[k]) for k in CONTROLLER_STATE_FIELDS]
    _finite(CONTROLLER_STATE, *data)
    return data


_STATE_PREFIX = _multi_array_cdr([(CONTROLLER_STATE_LABEL, len(CONTROLLER_STATE_FIELDS),
                                   len(CONTROLLER_STATE_FIELDS))], [])[:-4]
_STATE_DATA = struct.Struct(f'<I{-(len(_STATE_PREFIX) - 4 + 4) % 8}x'
                            f'{len(CONTROLLER_STATE_FIELDS)}d')


def controller_state_cdr(t: float, cmd: Command | None, status: int = 0, brake: bool = False,
                         rejected: int = 0, held: bool = False,
                         goal_reached: bool = False,
                         feedback: Sequence[float] | None = None) -> bytes:
    """:func:`controller_state_msg`, serialized (the same checks)."""
    data = _controller_state_data(t, cmd, status, brake, rejected, held, goal_reached,
                                  feedback)
    return _STATE_PREFIX + _STATE_DATA.pack(len(data), *data)


def reference_cdr(ref: Reference, stamp_ns: int, time_from_start_ns: int,
                  frame_id: str = 'odom', child_frame_id: str = 'base_link') -> bytes:
    """:func:`reference_to_msg`, serialized (the same checks)."""
    vals = [float(c) for c in ref]
    _finite('reference', *vals)
    sec, nsec = _split_time(stamp_ns)
    dsec, dnsec = divmod(int(time_from_start_ns), NS)
    qx, qy, qz, qw = yaw_to_quat(float(ref.theta))
    w = _CdrWriter()
    try:
        w._put(_II.pack(sec, nsec))
        w.string(frame_id)
        w.u32(1)
        w.string(child_frame_id)
        w.u32(1)                                   # points
        w.u32(1)                                   # transforms
        w.doubles((float(ref.x), float(ref.y), 0.0, qx, qy, qz, qw))
        w.u32(1)                                   # velocities
        w.doubles((float(ref.v), 0.0, 0.0, 0.0, 0.0, float(ref.w)))
        w.u32(1)                                   # accelerations
        w.doubles((float(ref.a), 0.0, 0.0, 0.0, 0.0, float(ref.alpha)))
        w.align(4)
        w._put(_II.pack(dsec, dnsec))
    except struct.error:
        msg = f'stamp {stamp_ns!r} / time_from_start {time_from_start_ns!r} ns out of range'
        raise ValueError(msg) from None
    return _CDR_LE + w.value()
