"""
``wire.decode`` is the one decoder: an rclpy message and rosbags' give identical records.

The decoder and the CDR codec import neither rclpy nor a message package (read
from their source, and by importing them and the bag reader with every such
import made to fail). A message serialized by rclpy and deserialized by
rosbags, as the bag reader does, decodes to the records (and the errors) its
rclpy original decodes to, and the bag reader's trajectory is the controller's.
"""

from __future__ import annotations

import ast
import math
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

from hypothesis import given, settings, strategies as st
import pytest
from smc_tracker.core.trajectory import TrajectoryError
from smc_tracker.ros.safety import InputError

# builds rclpy messages (no DDS traffic, no timing in it)
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

ROOT = Path(__file__).resolve().parents[2]
WIRE = ROOT / 'smc_tracker' / 'wire'
ROS = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'nav_msgs', 'geometry_msgs',
       'std_msgs', 'trajectory_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'rosidl_runtime_py')
# the modules the bag reader may use: no rclpy, no message package
ROS_FREE = ('decode.py', 'cdr.py', 'outgoing.py')

BLOCKER = """
import importlib, sys
ROS = {ros!r}
tried = []
class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ROS:
            tried.append(name)
            raise ModuleNotFoundError(f'No module named {{name!r}} (blocked: no ROS)')
        return None
sys.meta_path.insert(0, Blocker())
for m in sys.argv[1:]:
    try:
        importlib.import_module(m)
        print(m, 'ok', sorted(set(tried)))
    except ModuleNotFoundError:
        print(m, 'blocked', sorted(set(tried)))
    tried.clear()
"""


def _ros_imports(path: Path) -> list[str]:
    """Every import of a ROS module anywhere in ``path`` (function-level ones too)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        found += [f'{path.name}:{node.lineno}: {n}' for n in names if n.split('.')[0] in ROS]
    return found


def test_the_source_scan_sees_ros_imports() -> None:
    assert _ros_imports(WIRE / 'encode.py')       # it builds rclpy messages
    assert _ros_imports(WIRE / 'received.py')     # its fallback deserializes with rclpy


@pytest.mark.parametrize('module', ROS_FREE)
def test_decoder_and_codec_source_name_no_ros_module(module: str) -> None:
    assert _ros_imports(WIRE / module) == []


def test_decoder_codec_and_bag_reader_import_without_ros(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_')}
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    mods = ['smc_tracker.wire.decode', 'smc_tracker.wire.cdr', 'smc_tracker.wire.outgoing',
            'smc_tracker.bag.read', 'smc_tracker.wire.encode']
    proc = subprocess.run([sys.executable, '-c', BLOCKER.format(ros=ROS), *mods],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = dict(line.split(' ', 1) for line in proc.stdout.splitlines())
    for m in mods[:-1]:
        assert got[m] == 'ok []', (m, got[m])
    assert got['smc_tracker.wire.encode'].startswith('blocked'), got   # the blocker works


# ---- identical records from an rclpy message and from rosbags' ---------------------------

finite = st.floats(-1e3, 1e3, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)     # several turns: the unwrapping is seen
stamp = st.integers(0, 2 ** 31 * 10 ** 9 - 1)
frame = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=8)
# one point: (time step [ns], x, y, z, yaw, v, w, a, alpha, has velocities, has accelerations)
point = st.tuples(st.integers(1, 10 ** 9), finite, finite, st.floats(-1.0, 1.0), angle,
                  finite, finite, finite, finite, st.booleans(), st.booleans())


def _store() -> Any:
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _via_rosbags(msg: Any) -> Any:
    """``msg`` serialized by rclpy and deserialized by rosbags (the bag reader's message)."""
    from rclpy.serialization import serialize_message
    name = type(msg).__module__.split('.')[0] + '/msg/' + type(msg).__name__
    return _store().deserialize_cdr(bytes(serialize_message(msg)), name)


def _outcome(f: Any, *args: Any) -> str:
    """``repr`` of what ``f(*args)`` returns (types and NaN compared too), or of its error."""
    try:
        return repr(f(*args))
    except (ValueError, TrajectoryError, InputError) as exc:
        return f'{type(exc).__name__}: {exc}'


def _trajectory_msg(ns: int, frame_id: str, points: list[Any]) -> Any:
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Transform, Twist
    from smc_tracker.core.model import yaw_to_quat
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10 ** 9)
    msg.header.frame_id = frame_id
    msg.joint_names = ['base_link']
    t = 0
    for dt, x, y, z, yaw, v, w, a, al, has_vel, has_acc in points:
        t += dt
        pt = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = x, y, z
        q = tf.rotation
        q.x, q.y, q.z, q.w = yaw_to_quat(yaw)
        pt.transforms = [tf]
        if has_vel:
            pt.velocities = [Twist()]
            pt.velocities[0].linear.x, pt.velocities[0].angular.z = v, w
        if has_acc:
            pt.accelerations = [Twist()]
            pt.accelerations[0].linear.x, pt.accelerations[0].angular.z = a, al
        sec, nsec = divmod(t, 10 ** 9)
        pt.time_from_start = Duration(sec=sec, nanosec=nsec)
        msg.points.append(pt)
    return msg


@pytest.mark.ros
@settings(max_examples=60, deadline=None)
@given(stamp, frame, st.lists(point, min_size=1, max_size=6))
def test_a_trajectory_decodes_alike_from_rclpy_and_rosbags(ns: int, frame_id: str,
                                                           points: list[Any]) -> None:
    from smc_tracker.bag import read as bagio
    from smc_tracker.wire import decode
    msg = _trajectory_msg(ns, frame_id, points)
    rb = _via_rosbags(msg)
    assert type(rb) is not type(msg)
    for f in (decode.msg_to_trajectory, decode.msg_to_reference, decode.frame_of,
              decode.time_to_ns):
        arg = msg.header.stamp if f is decode.time_to_ns else msg
        arg_rb = rb.header.stamp if f is decode.time_to_ns else rb
        assert _outcome(f, arg_rb) == _outcome(f, arg), f.__name__
    for check in (True, False):
        assert (_outcome(decode.trajectory_references, rb, check)
                == _outcome(decode.trajectory_references, msg, check))
    refs = decode.trajectory_references(msg, False)
    assert all(abs(b.theta - a.theta) <= math.pi for a, b in zip(refs, refs[1:]))
    # the bag reader's trajectory is the one the controller tracks
    try:
        _start, _frame, traj = decode.msg_to_trajectory(msg)
    except TrajectoryError:
        return
    start, recorded = bagio._trajectory_of(rb)
    assert repr(recorded.points) == repr(traj.points)
    assert start == pytest.approx(ns * 1e-9, rel=1e-15, abs=1e-12)


@pytest.mark.ros
def test_the_bag_reader_times_points_as_the_controller() -> None:
    """300 points 10 ms apart: each ``time_from_start`` [s] to the bit the controller's."""
    from smc_tracker.bag import read as bagio
    from smc_tracker.wire import decode
    msg = _trajectory_msg(3 * 10 ** 9, 'odom', [(10 ** 7, 0.01 * k, 0.0, 0.0, 0.0, 1.0, 0.0,
                                                 0.0, 0.0, True, True) for k in range(300)])
    _start, _frame, traj = decode.msg_to_trajectory(msg)
    _start_s, recorded = bagio._trajectory_of(_via_rosbags(msg))
    assert [r.t for r in recorded.points] == [r.t for r in traj.points]
    assert traj.points[-1].t == 3.0 and traj.points[6].t == 0.07


# a point 100 ms after its predecessor, at the origin, 0.1 m/s along x
ONE_POINT = (10 ** 8, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, True, True)


@pytest.mark.ros
@pytest.mark.parametrize('field, value', [('x', math.nan), ('z', 1e9), ('qw', 0.5),
                                          ('v', math.inf), ('alpha', -1e7)])
def test_a_bad_point_is_refused_alike(field: str, value: float) -> None:
    from smc_tracker.wire import decode
    msg = _trajectory_msg(10 ** 9, 'odom', [ONE_POINT] * 3)
    pt = msg.points[1]
    if field in ('x', 'z'):
        setattr(pt.transforms[0].translation, field, value)
    elif field == 'qw':
        pt.transforms[0].rotation.w = value
    elif field == 'v':
        pt.velocities[0].linear.x = value
    else:
        pt.accelerations[0].angular.z = value
    rb = _via_rosbags(msg)
    got = _outcome(decode.msg_to_trajectory, rb)
    assert got.startswith('TrajectoryError: trajectory points[1]'), got
    assert got == _outcome(decode.msg_to_trajectory, msg)
    one = _trajectory_msg(10 ** 9, 'odom', [ONE_POINT])
    one.points = [pt]
    got = _outcome(decode.msg_to_reference, _via_rosbags(one))
    assert got.startswith('InputError: reference.'), got
    assert got == _outcome(decode.msg_to_reference, one)


@pytest.mark.ros
@settings(max_examples=40, deadline=None)
@given(finite, finite, angle, finite, finite, stamp, frame, frame)
def test_odometry_decodes_alike(x: float, y: float, th: float, v: float, w: float, ns: int,
                                f1: str, f2: str) -> None:
    from smc_tracker.wire import decode, encode
    msg = encode.state_to_odom((x, y, th, v, w), ns, f1, f2)
    rb = _via_rosbags(msg)
    assert _outcome(decode.odom_to_state, rb) == _outcome(decode.odom_to_state, msg)
    assert decode.frame_of(rb) == decode.frame_of(msg) == f1
    msg.pose.pose.orientation.w = 2.0          # not a unit quaternion: the same refusal
    got = _outcome(decode.odom_to_state, _via_rosbags(msg))
    assert got.startswith('InputError: odom.pose.orientation'), got
    assert got == _outcome(decode.odom_to_state, msg)


@pytest.mark.ros
def test_plan_commands_and_state_decode_alike() -> None:
    from smc_tracker.core.controllers import Command
    from smc_tracker.core.references import Reference
    from smc_tracker.wire import decode, encode
    refs = [Reference(0.1 * k, 0.5 * k, -0.2 * k, 3.0 * k, 0.0, 0.0, 0.0, 0.0)
            for k in range(5)]
    path = encode.path_msg(refs, 7 * 10 ** 9, 'map')
    path.poses[2].pose.orientation.w = 0.0         # no heading given: yaw NaN
    path.poses[2].pose.orientation.z = 0.0
    got = _outcome(decode.path_to_poses, _via_rosbags(path))
    assert 'nan' in got and got == _outcome(decode.path_to_poses, path)
    path.poses[3].pose.position.y = math.inf
    got = _outcome(decode.path_to_poses, _via_rosbags(path))
    assert got.startswith('TrajectoryError: plan poses[3]') and got == _outcome(
        decode.path_to_poses, path)
    for order in (('right', 'left'), ('left', 'right')):
        for stamp_ns, brake in ((None, False), (42, True)):
            tq = encode.torques_to_msg(1.5, -2.5, order, stamp_ns, brake)
            rb = _via_rosbags(tq)
            for f, args in ((decode.msg_to_torques, (order,)), (decode.command_stamp, ()),
                            (decode.command_brake, ())):
                assert _outcome(f, rb, *args) == _outcome(f, tq, *args), f.__name__
    for tw in (encode.velocity_to_twist(0.3, -0.4),
               encode.velocity_to_twist_stamped(0.3, -0.4, 99, 'base_link')):
        rb = _via_rosbags(tw)
        for f in (decode.twist_to_velocity, decode.command_stamp, decode.command_brake):
            assert _outcome(f, rb) == _outcome(f, tw), f.__name__
    assert decode.command_stamp(rb) == 99
    state = encode.controller_state_msg(1.25, Command(*[0.5] * len(Command._fields)), 0)
    rb = _via_rosbags(state)
    assert (_outcome(decode.controller_state_from_msg, rb)
            == _outcome(decode.controller_state_from_msg, state))
