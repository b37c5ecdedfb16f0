"""
A trajectory or plan over ``max_trajectory_points`` is refused from its bytes, undeserialized.

rclpy took seconds to deserialize a 200,000-point trajectory before the
controller could count its points; meanwhile no command, stop or status
went out. The controller's trajectory and plan subscriptions are raw: the
count is read from the CDR (``wire.cdr.trajectory_points_cdr``,
``path_poses_cdr``, checked here against rclpy's serialization), and an
oversized message is refused (a status, one log line) without a call to
``deserialize_message``. Over DDS in lockstep the command stream goes on
across the refusal: one command per odometry stamp, none missing, all
tracking.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
import signal
from typing import Iterator

from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from ros_helpers import (claim_domain, CONFIG, start_node, stop_all, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker.core.references import Circle, condition2, Reference
from smc_tracker.core.trajectory import from_reference
from smc_tracker.ros import trajectory_intake
from smc_tracker.ros.controller_node import SmcController
from smc_tracker.wire import cdr, decode, encode
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

# in-process nodes driven by hand, and one lockstep run: load-tolerant
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

BIG = 200_000
NS = 1_000_000_000
HANG = 120.0   # [s] only a hang takes this long


@functools.lru_cache(maxsize=8)   # bytes: the 37 MB one is built once for the module
def big_trajectory_cdr(n: int, frame: str = 'odom') -> bytes:
    """Serialize a MultiDOFJointTrajectory of ``n`` points (x = k mm, 10 ms apart)."""
    w = cdr._CdrWriter()
    w._put(cdr._II.pack(0, 0))
    w.string(frame)
    w.u32(0)                 # joint_names
    w.u32(n)                 # points
    for k in range(n):
        w.u32(1)
        w.doubles((0.001 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
        w.u32(1)
        w.doubles((0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
        w.u32(1)
        w.doubles((0.0,) * 6)
        w.align(4)
        w._put(cdr._II.pack(*divmod(10_000_000 * (k + 1), 1_000_000_000)))
    return cdr._CDR_LE + w.value()


def big_path_cdr(n: int, frame: str = 'odom') -> bytes:
    """Serialize a nav_msgs Path of ``n`` poses (x = k cm, stamped k 10 ms), as rclpy would."""
    w = cdr._CdrWriter()
    w._put(cdr._II.pack(0, 0))
    w.string(frame)
    w.u32(n)                 # poses
    for k in range(n):
        w.align(4)
        w._put(cdr._II.pack(*divmod(10_000_000 * k, NS)))
        w.string(frame)
        w.doubles((0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    return cdr._CDR_LE + w.value()


def test_counts_read_from_the_bytes_equal_rclpy() -> None:
    from rclpy.serialization import deserialize_message
    st = from_reference(Circle(), 2.0, 0.1)
    for frame in ('', 'o', 'odom', 'odom_frame'):
        msg = encode.trajectory_to_msg(st, 0, frame)
        for names in ([], ['a'], ['base', 'xyz12']):
            msg.joint_names = names
            assert cdr.trajectory_points_cdr(serialize_message(msg)) == len(st.points)
        for n in (0, 1, 5):
            path = encode.path_msg(list(st.points)[:n], 0, frame)
            assert cdr.path_poses_cdr(serialize_message(path)) == n
    # the test's own writer makes what rclpy reads
    small = deserialize_message(big_trajectory_cdr(3), MultiDOFJointTrajectory)
    assert [p.transforms[0].translation.x for p in small.points] == [0.0, 0.001, 0.002]
    assert cdr.trajectory_points_cdr(big_trajectory_cdr(3)) == 3
    poses = [Reference(0.01 * k, 0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) for k in range(4)]
    from nav_msgs.msg import Path as PathMsg   # (rclpy's padding bytes are not zeroed)
    assert deserialize_message(big_path_cdr(4), PathMsg) == encode.path_msg(poses, 0, 'odom')
    assert cdr.path_poses_cdr(big_path_cdr(4)) == 4
    # not CDR little endian, or cut short: None (the caller deserializes)
    assert cdr.trajectory_points_cdr(b'\x00\x00\x00\x00' + bytes(40)) is None
    assert cdr.trajectory_points_cdr(big_trajectory_cdr(3)[:14]) is None


@pytest.fixture
def node(ros_domain: int) -> Iterator[SmcController]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    # the tests stamp odometry by the node clock: a wide stamp tolerance keeps a test
    # held up by the machine's load from seeing it as stale
    n = SmcController(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('stamp_tolerance', value=3600.0)])
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.shutdown(context=ctx)


def test_oversized_trajectory_is_refused_before_deserialization(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    subs = {s.topic_name: s for s in node._raw_subs}   # taken by node.raw_taker's thread
    assert subs['/trajectory'].raw and subs['/plan'].raw
    calls = []
    real = trajectory_intake.deserialize_message

    def counting(raw: bytes, msg_type: object) -> object:
        calls.append(msg_type)
        return real(raw, msg_type)

    monkeypatch.setattr(trajectory_intake, 'deserialize_message', counting)
    logged: list[tuple[str, str]] = []
    monkeypatch.setattr(node, '_drain_log', lambda: (logged.extend(node.loop.log),
                                                     node.loop.log.clear()))
    node._on_trajectory_raw(big_trajectory_cdr(BIG))
    assert calls == [] and node.loop.rejected == 1 and not node.loop.trajs
    assert logged == [('error', f'trajectory refused: trajectory has {BIG} points, more '
                                f'than max_trajectory_points = 100000 (no motion)')]
    # a plan of too many poses, the same way
    node._on_plan_raw(big_path_cdr(100_001))
    assert calls == [] and node.loop.rejected == 2
    assert 'plan has 100001 poses, more than max_trajectory_points' in logged[-1][1]
    # within the limit: deserialized once and tracked
    node._on_trajectory_raw(big_trajectory_cdr(50))
    assert calls == [MultiDOFJointTrajectory] and len(node.loop.trajs) == 1


def test_command_stream_goes_on_across_the_refusal(tmp_path: Path) -> None:
    """
    Lockstep: the refusal falls between two steps, the commands go on, none missing.

    The robot is held (SIGSTOP) from the publication of the large trajectory until the
    controller has logged its refusal, so the refusal comes mid-run however slow the
    machine; on simulated time the held robot is no gap.
    """
    dt, k_steps, at = 0.01, 100, 50
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    common = {'lockstep': True, 'use_sim_time': True}
    big = big_trajectory_cdr(BIG)
    refused = f'trajectory has {BIG} points, more than max_trajectory_points'
    log = tmp_path / 'controller.log'
    with claim_domain() as domain:
        procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                            extra_params=common, log_path=log)]
        try:
            with TestGraph(domain) as g:
                odom = g.subscribe('odom', Odometry)
                cmds = g.subscribe('wheel_torques', Float64MultiArray)
                g.subscribe('controller_state', Float64MultiArray)
                pub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
                pub.publish(encode.trajectory_to_msg(from_reference(condition2(), 3.0, 0.05), 0,
                                                     'odom'))
                assert wait_for_controller(g, HANG)
                robot = start_node(
                    'smc_tracker.ros.robot_node', CONFIG, domain,
                    extra_params={**common, 'publish_clock': True,
                                  'max_duration': k_steps * dt, 'lockstep_subscribers': 2})
                procs.append(robot)
                assert len(g.wait_for_messages('odom', at, HANG)) >= at
                os.kill(robot.pid, signal.SIGSTOP)
                try:
                    held = len({decode.time_to_ns(m.header.stamp) for m in odom})
                    bad = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
                    bad.publish(big)
                    assert wait_for(lambda: refused in log.read_text(), HANG, g.spin_once), \
                        log.read_text()[-3000:]
                finally:
                    os.kill(robot.pid, signal.SIGCONT)
                g.wait_for_messages('odom', k_steps + 1, HANG)
                assert wait_for(lambda: len({decode.command_stamp(m) for m in cmds}) >= k_steps,
                                HANG, g.spin_once)
        finally:
            stop_all(procs)
    ctl = log.read_text()
    assert ctl.count(refused) == 1, ctl[-3000:]
    stamps = sorted({decode.command_stamp(m) for m in cmds} - {None})
    odom_stamps = sorted({decode.time_to_ns(m.header.stamp) for m in odom})
    # one command for every odometry stamp but the last (the run's end), none missing,
    # before the refusal and after it
    assert stamps == odom_stamps[:len(stamps)] and len(stamps) >= k_steps, (
        len(stamps), len(odom_stamps))
    assert held < k_steps and stamps[-1] >= k_steps * 10_000_000 - 10_000_000, (held, stamps[-1])
    assert all(not decode.command_brake(m) for m in cmds), 'a stop in the stream'


def test_a_large_trajectory_is_converted_off_the_control_thread(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    """Control steps go on while a worker deserializes; the trajectory is taken at a step."""
    import threading
    release = threading.Event()
    order: list[str] = []
    real = trajectory_intake.deserialize_message

    def held(raw: bytes, msg_type: object) -> object:
        order.append(f'deserialize on {threading.current_thread().name}')
        assert release.wait(30.0)
        return real(raw, msg_type)

    monkeypatch.setattr(trajectory_intake, 'deserialize_message', held)
    node._on_trajectory_raw(big_trajectory_cdr(5000))
    order.append('callback returned')
    # control steps while the worker is held: odometry taken, steps answered
    # (stamps near the node clock: a stamp is judged against it)
    t0 = node.get_clock().now().nanoseconds
    for k in range(5):
        node._on_odom(cdr.odom_cdr((0.0, 0.0, 0.0, 0.0, 0.0), t0 + k * 10_000_000))
    assert node.loop.odom is not None and node.loop.odom[0] == t0 + 40_000_000
    assert not node.loop.trajs
    release.set()
    node._jobs.join()
    assert order[0] == 'callback returned'
    assert order[1] == 'deserialize on trajectory_worker'
    assert not node.loop.trajs            # taken by the control thread, at its next step
    node._on_odom(cdr.odom_cdr((0.0, 0.0, 0.0, 0.0, 0.0), t0 + 50_000_000))
    assert len(node.loop.trajs) == 1 and len(node.loop.trajs[0].traj.points) == 5000
    # a small one is taken at once, on the callback's thread
    node._on_trajectory_raw(big_trajectory_cdr(10))
    assert len(node.loop.trajs) >= 1 and order[-1] == 'deserialize on MainThread'


def test_out_of_memory_refuses_the_message_and_nothing_else_breaks(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_memory(raw: bytes, msg_type: object) -> object:
        raise MemoryError

    monkeypatch.setattr(trajectory_intake, 'deserialize_message', no_memory)
    logged: list[tuple[str, str]] = []
    monkeypatch.setattr(node, '_drain_log', lambda: (logged.extend(node.loop.log),
                                                     node.loop.log.clear()))
    raw = big_trajectory_cdr(20)
    node._on_trajectory_raw(raw)
    assert node.loop.rejected == 1 and not node.loop.trajs
    assert logged == [('error', f'trajectory refused: trajectory of {len(raw)} bytes does not '
                                'fit in memory (no motion)')]
    monkeypatch.setattr(trajectory_intake, 'time_plan', lambda *a, **k: no_memory(b'', None))
    monkeypatch.setattr(trajectory_intake, 'deserialize_message', rclpy.serialization.
                        deserialize_message)
    poses = [Reference(0.0, 0.1 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) for k in range(5)]
    node._on_plan_raw(serialize_message(encode.path_msg(poses, 0, 'odom')))
    assert node.loop.rejected == 2 and 'does not fit in memory' in logged[-1][1]


def _twin_callbacks(node: SmcController, topic: str) -> dict[str, object]:
    """Return the (latched, volatile) callbacks of the twin subscriptions of ``topic``."""
    subs = [s for s in node._raw_subs if s.topic_name == topic]
    assert len(subs) == 2
    by = {('latched' if s.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
           else 'volatile'): s.callback for s in subs}
    assert set(by) == {'latched', 'volatile'}
    return by


def test_the_twin_filter_reads_no_large_message_whole_on_the_control_thread(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    A copy on both subscriptions: one refusal or one trajectory; no whole digest on this thread.

    The digest of a whole 37 MB message held the control thread some 75 ms per
    copy. Here every digest is recorded with its thread and the bytes it read.
    """
    import hashlib
    import threading
    from smc_tracker.ros import twin_inputs
    hashed: list[tuple[str, int]] = []
    real = hashlib.blake2b

    class Recording:
        """hashlib's blake2b, recording (thread, bytes read)."""

        def __init__(self, data: bytes = b'', digest_size: int = 64) -> None:
            self.h = real(data, digest_size=digest_size)
            hashed.append((threading.current_thread().name, len(data)))

        def update(self, data: bytes) -> None:
            hashed.append((threading.current_thread().name, len(data)))
            self.h.update(data)

        def digest(self) -> bytes:
            return self.h.digest()

    monkeypatch.setattr(twin_inputs, 'hashlib', type('H', (), {'blake2b': Recording}))
    logged: list[tuple[str, str]] = []
    monkeypatch.setattr(node, '_drain_log', lambda: (logged.extend(node.loop.log),
                                                     node.loop.log.clear()))
    cb = _twin_callbacks(node, '/trajectory')
    main = threading.current_thread().name

    def read_here() -> int:
        return sum(n for t, n in hashed if t == main)

    big = big_trajectory_cdr(BIG)
    cb['latched'](big)
    cb['volatile'](big)   # its copy: dropped
    assert node.loop.rejected == 1 and len(logged) == 1 and 'refused' in logged[0][1]
    assert read_here() == 2 * (8 + 2 * twin_inputs.SAMPLE_BYTES)   # its length and ends, twice
    cb['latched'](big)    # the same message sent again: a new one, refused again
    assert node.loop.rejected == 2 and len(logged) == 2
    # within the limit, converted by the worker: its digest too
    hashed.clear()
    large = big_trajectory_cdr(5000)
    cb['latched'](large)
    cb['volatile'](large)
    node._jobs.join()
    assert read_here() == 0
    assert sum(n for t, n in hashed if t == 'trajectory_worker') == 2 * len(large)
    t0 = node.get_clock().now().nanoseconds
    node._on_odom(cdr.odom_cdr((0.0, 0.0, 0.0, 0.0, 0.0), t0))   # taken at the next step
    assert node.loop.seq == 1 and len(node.loop.trajs) == 1
    assert node.loop.rejected == 2
    # a small one is judged here, whole (it costs what its conversion here costs)
    hashed.clear()
    small = big_trajectory_cdr(10)
    cb['volatile'](small)
    cb['latched'](small)
    assert read_here() == 2 * len(small) and node.loop.seq == 2


def test_sampled_digest_tells_length_and_ends() -> None:
    from smc_tracker.ros.twin_inputs import digest, SAMPLE_BYTES, sampled_digest
    a = bytes(range(256)) * 1000
    assert sampled_digest(a) == sampled_digest(bytes(a)) and len(sampled_digest(a)) == 17
    assert sampled_digest(a) != sampled_digest(a + b'\x00')              # the length
    assert sampled_digest(a) != sampled_digest(b'\x01' + a[1:])          # the first bytes
    assert sampled_digest(a) != sampled_digest(a[:-1] + b'\x00')         # the last bytes
    mid = len(a) // 2   # outside both ends: not read
    assert sampled_digest(a) == sampled_digest(a[:mid] + b'\x07' + a[mid + 1:])
    assert digest(a) != digest(a[:mid] + b'\x07' + a[mid + 1:])
    short = b'abc'      # shorter than the ends: all of it, once
    assert sampled_digest(short) != sampled_digest(b'abd')
    assert mid > SAMPLE_BYTES and len(a) - mid > SAMPLE_BYTES
    assert sampled_digest(a) != digest(a)


def test_trajectories_are_taken_by_their_own_thread_and_handled_by_the_node_s(
        ros_domain: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    No executor takes the trajectory and plan subscriptions: rclpy's take holds the GIL.

    They are taken by ``raw_take``'s thread (rcl through ctypes: the bytes
    rclpy serializes, as a view of rcl's buffer) and handled on the thread
    that spins the node, at its next check; lockstep keeps the executor's take.
    """
    import threading
    from rclpy.experimental import EventsExecutor
    from smc_tracker.ros import raw_take
    assert raw_take.available()
    seen: list[tuple[str, str, bytes]] = []
    real_on_raw = SmcController._on_raw
    real_take = raw_take.RawTaker._take

    def on_raw(self: SmcController, source: str, raw: object, twin: object) -> None:
        seen.append(('handled', threading.current_thread().name, bytes(raw)))  # type: ignore
        real_on_raw(self, source, raw, twin)  # type: ignore[arg-type]

    def take(self: raw_take.RawTaker, sub: object) -> object:
        view = real_take(self, sub)  # type: ignore[arg-type]
        if view is not None:
            seen.append(('taken', threading.current_thread().name, b''))
        return view

    monkeypatch.setattr(SmcController, '_on_raw', on_raw)
    monkeypatch.setattr(raw_take.RawTaker, '_take', take)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = SmcController(context=ctx)
    src = rclpy.create_node('trajectory_source', context=ctx)
    ex = EventsExecutor(context=ctx)
    try:
        assert getattr(node, 'raw_taker', None) is not None
        topics = [s.topic_name for s in node.subscriptions]
        assert '/trajectory' not in topics and '/plan' not in topics and '/odom' in topics
        raw_topics = sorted(s.topic_name for s in node._raw_subs)
        assert raw_topics == ['/plan', '/plan', '/trajectory', '/trajectory']
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = src.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
        msg = encode.trajectory_to_msg(from_reference(Circle(), 2.0, 0.05), 0, 'odom')
        # both readers matched first: on the intake participant (another participant than
        # the publisher's) the volatile one gets only what is published after its match
        assert wait_for(lambda: pub.get_subscription_count() >= 2, 60.0)
        pub.publish(msg)
        ex.add_node(node)
        ex.add_node(src)
        wait_for(lambda: len(node.loop.trajs) == 1 and len(seen) >= 4, 60.0,
                 lambda: ex.spin_once(timeout_sec=0.05))
        ex.spin_once(timeout_sec=0.2)
        main = threading.current_thread().name
        # two copies (latched and volatile subscription), each taken there, handled here
        assert sorted((k, t) for k, t, _ in seen) == [('handled', main), ('handled', main),
                                                      ('taken', 'raw_take'),
                                                      ('taken', 'raw_take')]
        # the message published (its alignment padding is the writer's: not compared)
        from rclpy.serialization import deserialize_message
        copies = [raw for k, _, raw in seen if k == 'handled']
        assert copies[0] == copies[1]
        assert deserialize_message(copies[0], MultiDOFJointTrajectory) == msg
        assert node.loop.seq == 1 and node.raw_taker is not None
        assert node.raw_taker.taken == 2
    finally:
        ex.shutdown()
        taker = node.raw_taker
        node.destroy_node()
        src.destroy_node()
        rclpy.shutdown(context=ctx)
    assert taker is not None and taker.closed and taker.thread is None


def test_lockstep_keeps_the_executor_s_take(ros_domain: int) -> None:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = SmcController(context=ctx, parameter_overrides=[
            rclpy.parameter.Parameter('lockstep', value=True)])
        assert node.raw_taker is None
        assert [s.topic_name for s in node.subscriptions].count('/trajectory') == 2
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_a_large_active_trajectory_is_published_off_the_control_thread(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    ``active_trajectory`` of more than 1000 points is built by the worker; steps go on.

    Built on the control thread it held it 4.9 s for 50,000 points, and the gap
    re-timed the trajectory, which announced it again (a second hold).
    """
    import threading
    release = threading.Event()
    built: list[str] = []
    real = encode.trajectory_to_msg

    def held(*args: object) -> object:
        built.append(threading.current_thread().name)
        assert threading.current_thread() is not threading.main_thread(), \
            'active_trajectory built on the control thread'
        assert release.wait(30.0)
        return real(*args)  # type: ignore[arg-type]

    def odom() -> None:   # stamped by the node clock (a stamp is judged against it)
        node._on_odom(cdr.odom_cdr((0.0, 0.0, 0.0, 0.0, 0.0), node.get_clock().now().nanoseconds))

    odom()
    node._on_trajectory_raw(big_trajectory_cdr(5000))
    node._jobs.join()
    node._wires.clear()   # as a plan's: no received bytes to announce again
    monkeypatch.setattr(encode, 'trajectory_to_msg', held)
    sent = node.gate.sent
    odom()   # the first step starts it: the worker builds active_trajectory, held there
    assert wait_for(lambda: bool(built), HANG), 'active_trajectory never built'
    for _ in range(4):   # steps while the worker is held
        odom()
    assert node.loop.seq == 1 and node.tracked_traj is not None
    assert node.gate.sent == sent + 5 and node.steps >= 5
    assert built == ['trajectory_worker'] and not release.is_set()
    release.set()
    node._jobs.join()
    # a small one: at once, on the control thread
    monkeypatch.setattr(encode, 'trajectory_to_msg', lambda *a: built.append('small') or real(*a))
    node._on_trajectory_raw(big_trajectory_cdr(10))
    node._wires.clear()
    odom()
    assert built[-1] == 'small' and node.loop.seq == 2
