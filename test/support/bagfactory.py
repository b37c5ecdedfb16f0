"""
Synthetic rosbag2 bags of this package's topics, for the tests.

The run is a real closed-loop simulation (``core.simulate.simulate_one``,
scalar backend, heading through the quaternion round trip as a node sees it);
its samples are written with ``rosbags`` in the layouts of docs/interfaces.md,
in sqlite3 or MCAP. Stamps are ``T0 + t_k`` (sim time offset, so the reader
must use the run start, not zero).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.model import yaw_to_quat
from smc_tracker.core.records import RunRecord
from smc_tracker.core.references import condition2
from smc_tracker.core.simulate import RunSpec, simulate_one
from smc_tracker.interface import CONTROLLER_STATE_FIELDS, CONTROLLER_STATE_LABEL

T0_NS = 1_000_000_000_000  # [ns] stamp of t = 0 (1000 s of sim time)
TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def simulated_run(controller: str = 'smc', law: str = 'proposed', duration: float = 2.0,
                  dt: float = 0.005) -> tuple[RunRecord, ControllerParams]:
    """One offline run of Condition 2 from the origin; returns (run record, params)."""
    prm = ControllerParams(controller=controller, law=law, dt=dt)
    traj = condition2()
    run = simulate_one(traj, RunSpec(params=prm), duration, dt, backend='scalar',
                       yaw_through_quaternion=True)
    return run, prm


def _time(ns: int) -> Any:
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int, frame: str) -> Any:
    return T['std_msgs/msg/Header'](stamp=_time(ns), frame_id=frame)


def _quat(yaw: float) -> Any:
    qx, qy, qz, qw = yaw_to_quat(yaw)
    return T['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)


def _vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def _twist(v: float, w: float) -> Any:
    return T['geometry_msgs/msg/Twist'](linear=_vec(v), angular=_vec(0.0, 0.0, w))


def odom_msg(ns: int, x: float, y: float, th: float, v: float, w: float) -> Any:
    """nav_msgs/Odometry of a planar pose and twist."""
    pose = T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
                                       orientation=_quat(th))
    return T['nav_msgs/msg/Odometry'](
        header=_header(ns, 'odom'), child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=_twist(v, w),
                                                         covariance=np.zeros(36)))


def reference_msg(ns: int, t_from_start: float, ref: np.ndarray) -> Any:
    """Build a MultiDOFJointTrajectory with one point; ``ref`` in Reference field order."""
    _, x, y, th, v, w, a, al = (float(c) for c in ref)
    tfs = int(round(t_from_start * 1e9))
    pt = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[T['geometry_msgs/msg/Transform'](translation=_vec(x, y), rotation=_quat(th))],
        velocities=[_twist(v, w)], accelerations=[_twist(a, al)],
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=tfs // 1_000_000_000,
                                                             nanosec=tfs % 1_000_000_000))
    return T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
        header=_header(ns, 'odom'), joint_names=['base_link'], points=[pt])


def trajectory_msg(start_ns: int, refs: list[Any], frame: str = 'odom') -> Any:
    """Build a MultiDOFJointTrajectory of many points (``Reference``, t from the start [s])."""
    pts = []
    for r in refs:
        tfs = int(round(r.t * 1e9))
        pts.append(T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[T['geometry_msgs/msg/Transform'](translation=_vec(r.x, r.y),
                                                         rotation=_quat(r.theta))],
            velocities=[_twist(r.v, r.w)], accelerations=[_twist(r.a, r.alpha)],
            time_from_start=T['builtin_interfaces/msg/Duration'](sec=tfs // 1_000_000_000,
                                                                 nanosec=tfs % 1_000_000_000)))
    return T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
        header=_header(start_ns, frame), joint_names=['base_link'], points=pts)


def array_msg(values: list[float], label: str = '') -> Any:
    """std_msgs/Float64MultiArray, layout.dim[0].label = ``label``."""
    dim = T['std_msgs/msg/MultiArrayDimension'](label=label, size=len(values), stride=len(values))
    return T['std_msgs/msg/Float64MultiArray'](
        layout=T['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0),
        data=np.asarray(values, dtype=np.float64))


def run_messages(run: RunRecord, names: dict[str, str] | None = None,
                 state: bool = True, command: bool = True) -> list[tuple[str, str, int, Any]]:
    """(topic, type, bag time [ns], message) of a simulated run, in bag order."""
    nm = {'odom': '/odom', 'reference': '/reference', 'controller_state': '/controller_state',
          'wheel_torques': '/wheel_torques'}
    nm.update(names or {})
    t, st, ref = run.t, run.state, run.ref
    k_ctrl = run.steps
    out = []
    for k in range(len(t)):
        if not np.all(np.isfinite(st[k])):
            break
        ns = T0_NS + int(round(float(t[k]) * 1e9))
        out.append((nm['reference'], 'trajectory_msgs/msg/MultiDOFJointTrajectory', ns + 10_000,
                    reference_msg(ns, float(t[k]), ref[k])))
        out.append((nm['odom'], 'nav_msgs/msg/Odometry', ns + 20_000,
                    odom_msg(ns, *(float(c) for c in st[k]))))
        if k >= k_ctrl:
            continue
        if state:
            row = []
            for f in CONTROLLER_STATE_FIELDS:
                if f == 't':
                    row.append(ns // 1_000_000_000 + 1e-9 * (ns % 1_000_000_000))
                elif f == 'status':
                    row.append(0.0)
                elif run.has_signal(f):
                    row.append(float(run.signal(f)[k]))
                else:   # a node's fields a simulated run lacks: tracking forward, no stop
                    row.append(1.0 if f == 'direction' else 0.0)
            out.append((nm['controller_state'], 'std_msgs/msg/Float64MultiArray', ns + 30_000,
                        array_msg(row, CONTROLLER_STATE_LABEL)))
        if command:
            out.append((nm['wheel_torques'], 'std_msgs/msg/Float64MultiArray', ns + 40_000,
                        array_msg([float(run.signal('tau_r')[k]),
                                   float(run.signal('tau_l')[k])])))
    return out


def extra_messages(t_end: float) -> list[tuple[str, str, int, Any]]:
    """Unrelated traffic: /rosout logs and /tf at 20 Hz, /battery as Float64MultiArray."""
    out = []
    n = int(t_end * 20)
    for i in range(n):
        ns = T0_NS + i * 50_000_000 + 5_000
        log = T['rcl_interfaces/msg/Log'](stamp=_time(ns), level=20, name='other', msg=f'tick {i}',
                                          file='x.cpp', function='f', line=i)
        out.append(('/rosout', 'rcl_interfaces/msg/Log', ns, log))
        tf = T['geometry_msgs/msg/TransformStamped'](
            header=_header(ns, 'map'), child_frame_id='odom',
            transform=T['geometry_msgs/msg/Transform'](translation=_vec(1.0), rotation=_quat(0.0)))
        out.append(('/tf', 'tf2_msgs/msg/TFMessage', ns + 1, T['tf2_msgs/msg/TFMessage'](
            transforms=[tf])))
        out.append(('/battery', 'std_msgs/msg/Float64MultiArray', ns + 2,
                    array_msg([12.0 - 0.01 * i])))
    return out


def write_bag(path: str | Path, messages: list[tuple[str, str, int, Any]],
              storage: str = 'sqlite3') -> Path:
    """Write ``messages`` (topic, type, bag time [ns], message) to a new bag at ``path``."""
    plugin = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}[storage]
    path = Path(path)
    conns: dict[tuple[str, str], Any] = {}
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for topic, typ, ns, msg in sorted(messages, key=lambda m: m[2]):
            key = (topic, typ)
            if key not in conns:
                conns[key] = writer.add_connection(topic, typ, typestore=TS)
            writer.write(conns[key], ns, TS.serialize_cdr(msg, typ))
    return path


def storage_file(bag: Path) -> Path:
    """Return the single storage file (.mcap or .db3) of a bag directory."""
    files = sorted(bag.glob('*.mcap')) + sorted(bag.glob('*.db3'))
    assert len(files) == 1, files
    return files[0]


def truncate(bag: Path, fraction: float) -> int:
    """Cut the bag's storage file to ``fraction`` of its size; returns the new size [bytes]."""
    f = storage_file(bag)
    data = f.read_bytes()
    n = int(math.floor(len(data) * fraction))
    f.write_bytes(data[:n])
    return n


def replay_bag(path: str | Path) -> list[tuple[str, str, int, Any]]:
    """
    Write a 3 s bag: odometry every 300 ms, the reference 100 ms and /battery 200 ms later.

    Returns its messages in stamp order (the replay test's and bench_replay's input).
    """
    run, _ = simulated_run(duration=3.0, dt=0.3)
    msgs = []
    for k in range(len(run.t)):
        ns = T0_NS + k * 300_000_000
        msgs.append(('/odom', 'nav_msgs/msg/Odometry', ns,
                     odom_msg(ns, *(float(c) for c in run.state[k]))))
        msgs.append(('/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
                     ns + 100_000_000, reference_msg(ns, 0.3 * k, run.ref[k])))
        msgs.append(('/battery', 'std_msgs/msg/Float64MultiArray', ns + 200_000_000,
                     array_msg([12.0 - 0.01 * k])))
    write_bag(path, msgs, 'mcap')
    return sorted(msgs, key=lambda m: m[2])
