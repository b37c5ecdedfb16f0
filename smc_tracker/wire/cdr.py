"""
The per-step messages as serialized bytes: the CDR fast path, without rclpy.

The messages of every control period are built and read as their serialized
bytes (the XCDR1 little-endian form rmw_fastrtps gives and takes;
``publish(bytes)`` and raw subscriptions), byte for byte what
``rclpy.serialization.serialize_message`` makes of the message the
:mod:`~smc_tracker.wire.encode` function of the same name builds
(``test_wire.py``). In a fleet process this cut the per-robot step cost:
rclpy's conversion of an Odometry to Python alone took about 150 us
(docs/performance.md, the fleet section). The readers give None for bytes in
any other encoding, or that do not parse; :mod:`smc_tracker.wire.received`
then deserializes them and decodes the message with
:mod:`smc_tracker.wire.decode`, so every check and error text stays the
decoder's. Nothing here imports rclpy or a message package.
"""

from __future__ import annotations

import functools
import struct
from typing import Sequence

from smc_tracker.core.controllers import Command
from smc_tracker.core.model import quat_to_yaw, yaw_to_quat
from smc_tracker.core.references import Reference
from smc_tracker.errors import InputError, OutOfRangeError
from smc_tracker.interface import (BRAKE_LABEL, CONTROLLER_STATE_FIELDS, CONTROLLER_STATE_LABEL,
                                   NS)
from smc_tracker.ros import safety
from smc_tracker.wire.decode import stamp_of_labels
from smc_tracker.wire.outgoing import (controller_state_data, covariances, finite,
                                       torque_layout)

__all__ = [
    'odom_cdr', 'parse_odom', 'trajectory_points_cdr', 'path_poses_cdr', 'odom_stamp_cdr',
    'with_header_stamp_cdr', 'torques_cdr', 'multi_array_from_cdr', 'parse_torques',
    'controller_state_cdr', 'reference_cdr',
]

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
        raise OutOfRangeError(msg)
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
    pc, tc = covariances(pose_variance, twist_variance)
    return frames, struct.pack('<36d', *pc), struct.pack('<36d', *tc)


def odom_cdr(state: Sequence[float], stamp_ns: int, frame_id: str = 'odom',
             child_frame_id: str = 'base_link', pose_variance: float = 1e-6,
             twist_variance: float = 1e-6) -> bytes:
    """
    Serialize :func:`~smc_tracker.wire.encode.state_to_odom`'s message.

    NonFiniteError for a NaN or inf, OutOfRangeError for a stamp Time cannot hold.
    """
    x, y, th, v, w = (float(c) for c in state)
    finite('odom state', x, y, th, v, w, pose_variance, twist_variance)
    sec, nsec = _split_time(stamp_ns)
    frames, pc, tc = _odom_blobs(frame_id, child_frame_id, float(pose_variance),
                                 float(twist_variance))
    qx, qy, qz, qw = yaw_to_quat(th)
    try:
        stamp = _II.pack(sec, nsec)
    except struct.error:
        msg = f'stamp {stamp_ns!r} ns does not fit builtin_interfaces/Time'
        raise OutOfRangeError(msg) from None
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


def parse_odom(raw: bytes) -> tuple[int, tuple[float, float, float, float, float], str] | None:
    """
    Read a serialized ``nav_msgs/Odometry``: (stamp [ns], (x, y, theta, v, w), frame_id).

    The same result and the same checks as
    :func:`~smc_tracker.wire.decode.odom_to_state` (InputError); only the
    fields read come out of the bytes. None when the bytes are not
    little-endian CDR of that layout (the caller then deserializes them:
    :func:`smc_tracker.wire.received.odom_from_cdr`).
    """
    try:
        if raw[:2] != _CDR_LE[:2] or len(raw) < 16:
            return None
        sec, nsec = _II.unpack_from(raw, 4)
        frame, o = _cdr_string_at(raw, 12)
        _child, o = _cdr_string_at(raw, o)
        o += -(o - 4) % 8
        f = _D85.unpack_from(raw, o)
    except struct.error:
        return None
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
        raise InputError(msg)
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
    """:func:`~smc_tracker.wire.encode.torques_to_msg`, serialized (the same checks)."""
    return _multi_array_cdr(*torque_layout(tau_r, tau_l, joint_order, stamp_ns, brake))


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


def parse_torques(raw: bytes, joint_order: Sequence[str] = ('right', 'left')
                  ) -> tuple[tuple[float, float], int | None, bool] | None:
    """
    Read a serialized ``wheel_torques``: ((tau_R, tau_L), answered stamp or None, brake).

    :func:`~smc_tracker.wire.decode.msg_to_torques`, ``command_stamp`` and
    ``command_brake`` on the bytes (ValueError as ``msg_to_torques``). None
    when the bytes do not parse (the caller then deserializes them:
    :func:`smc_tracker.wire.received.torques_from_cdr`).
    """
    parsed = multi_array_from_cdr(raw)
    if parsed is None:
        return None
    labels, data = parsed
    if len(data) != 2:
        msg_ = f'wheel_torques must hold 2 values, got {len(data)}'
        raise InputError(msg_)
    by = dict(zip(joint_order, (float(data[0]), float(data[1]))))
    return ((by['right'], by['left']), stamp_of_labels(labels),
            any(lb == BRAKE_LABEL for lb in labels))


_STATE_PREFIX = _multi_array_cdr([(CONTROLLER_STATE_LABEL, len(CONTROLLER_STATE_FIELDS),
                                   len(CONTROLLER_STATE_FIELDS))], [])[:-4]
_STATE_DATA = struct.Struct(f'<I{-(len(_STATE_PREFIX) - 4 + 4) % 8}x'
                            f'{len(CONTROLLER_STATE_FIELDS)}d')


def controller_state_cdr(t: float, cmd: Command | None, status: int = 0, brake: bool = False,
                         rejected: int = 0, held: bool = False,
                         goal_reached: bool = False,
                         feedback: Sequence[float] | None = None) -> bytes:
    """:func:`~smc_tracker.wire.encode.controller_state_msg`, serialized (the same checks)."""
    data = controller_state_data(t, cmd, status, brake, rejected, held, goal_reached,
                                 feedback)
    return _STATE_PREFIX + _STATE_DATA.pack(len(data), *data)


def reference_cdr(ref: Reference, stamp_ns: int, time_from_start_ns: int,
                  frame_id: str = 'odom', child_frame_id: str = 'base_link') -> bytes:
    """:func:`~smc_tracker.wire.encode.reference_to_msg`, serialized (the same checks)."""
    vals = [float(c) for c in ref]
    finite('reference', *vals)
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
        raise OutOfRangeError(msg) from None
    return _CDR_LE + w.value()
