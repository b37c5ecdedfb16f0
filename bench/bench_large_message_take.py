"""
Benchmark: what taking one large serialized message costs the other threads of the process.

A subscription (raw, transient local) on a node that no executor spins is
taken by a thread that polls it every 5 ms, while the main thread spins a
5 ms timer on another node; another process publishes one
``MultiDOFJointTrajectory`` of N points (default 200,000: 37 MB). The result
is the largest interval of the timer around the take and the take's own
duration, for two ways of taking it, alternated in fresh processes:

- ``rclpy``: ``Subscription.handle.take_message(type, raw=True)``, as every
  rclpy executor takes a raw subscription;
- ``rcl_ctypes``: ``rcl_take_serialized_message`` called through ctypes
  (which releases the interpreter lock for the call) into an rcutils buffer,
  read without a copy.

A timer interval near the take's duration: the take holds the interpreter
(no other Python thread runs); near the timer's 5 ms: it does not.

Run: ``python bench/bench_large_message_take.py [--points N] [--domain ID] [--repeats K]``.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402

NAME = 'large_message_take'
TIMER = 0.005   # [s] the main thread's timer period
POLL = 0.005    # [s] the reader thread's polling period
MODES = ('rclpy', 'rcl_ctypes')


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):   # rcutils_uint8_array_t = rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


def _libs() -> tuple[Any, Any]:
    lib = Path(sys.prefix) / 'lib'
    rcutils = ctypes.CDLL(str(lib / 'librcutils.so'))
    rcl = ctypes.CDLL(str(lib / 'librcl.so'))
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                                                ctypes.c_void_p, ctypes.c_void_p]
    return rcutils, rcl


def one(mode: str, points: int, domain: int) -> dict[str, Any]:
    """Take one message of ``points`` points by ``mode`` (this process); return its figures."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    rcutils, rcl = _libs()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    timer_node = rclpy.create_node('take_bench_timer', context=ctx)
    reader_node = rclpy.create_node('take_bench_reader', context=ctx)   # spun by no executor
    ticks: list[float] = []
    timer_node.create_timer(TIMER, lambda: ticks.append(time.monotonic()))
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sub = reader_node.create_subscription(MultiDOFJointTrajectory, 'trajectory',
                                          lambda m: None, latched, raw=True)
    got: list[tuple[float, float, int]] = []
    stop = threading.Event()

    def reader() -> None:
        arr = _Uint8Array()
        alloc = rcutils.rcutils_get_default_allocator()
        rcutils.rcutils_uint8_array_init(ctypes.byref(arr), ctypes.c_size_t(0),
                                         ctypes.byref(alloc))
        info = ctypes.create_string_buffer(512)   # rmw_message_info_t (smaller)
        try:
            while not got and not stop.is_set():
                t0 = time.monotonic()
                if mode == 'rcl_ctypes':
                    ret = rcl.rcl_take_serialized_message(ctypes.c_void_p(sub.handle.pointer),
                                                          ctypes.byref(arr), info, None)
                    if ret == 0:   # RCL_RET_OK; otherwise nothing to take yet
                        view = (ctypes.c_char * arr.buffer_length).from_address(arr.buffer)
                        got.append((t0, time.monotonic(), len(memoryview(view))))
                else:
                    with sub.handle:
                        r = sub.handle.take_message(sub.msg_type, True)
                    if r is not None:
                        got.append((t0, time.monotonic(), len(r[0])))
                time.sleep(POLL)
        finally:
            rcutils.rcutils_uint8_array_fini(ctypes.byref(arr))

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(timer_node)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONPATH'] = str(common.REPO) + os.pathsep + env.get('PYTHONPATH', '')
    publisher = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve().parent / 'bench_large_messages.py'),
         '--publish', str(points), '--delay', '2.0'], env=env, stdout=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 120.0
        while time.monotonic() < end and not got:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        stop.set()
        publisher.kill()
        publisher.wait()
        thread.join(5.0)
        reader_node.destroy_node()
        timer_node.destroy_node()
        rclpy.shutdown(context=ctx)
    if not got:
        return {'mode': mode, 'taken': False}
    t0, t1, size = got[0]
    t = np.array(ticks)
    d = np.diff(t)
    around = (t[1:] > t0 - 1.0) & (t[1:] < t1 + 1.0)
    return {'mode': mode, 'taken': True, 'bytes': size, 'take_s': t1 - t0,
            'max_timer_interval_around_s': float(d[around].max()),
            'median_timer_interval_s': float(np.median(d))}


def run(points: int, domain: int, repeats: int, out_dir: Path | None = None) -> dict[str, Any]:
    """Alternate the modes ``repeats`` times, each in a fresh process; write the results."""
    runs = []
    for _ in range(repeats):
        for mode in MODES:
            out = subprocess.run([sys.executable, __file__, '--one', mode, '--points',
                                  str(points), '--domain', str(domain)],
                                 capture_output=True, text=True, timeout=300)
            line = [ln for ln in out.stdout.splitlines() if ln.startswith('{')]
            runs.append(json.loads(line[-1]) if line else {'mode': mode, 'taken': False,
                                                           'stderr': out.stderr[-500:]})
    summary = {}
    for mode in MODES:
        ok = [r for r in runs if r['mode'] == mode and r['taken']]
        summary[mode] = {
            'runs': len(ok),
            'take_s_median': float(np.median([r['take_s'] for r in ok])) if ok else None,
            'max_timer_interval_s_median': (float(np.median(
                [r['max_timer_interval_around_s'] for r in ok])) if ok else None),
            'max_timer_interval_s_max': (max(r['max_timer_interval_around_s'] for r in ok)
                                         if ok else None)}
    data = {'settings': {'points': points, 'timer_period_s': TIMER, 'poll_period_s': POLL,
                         'repeats': repeats, 'domain_id': domain},
            'summary': summary, 'runs': runs}
    path = common.write_json(NAME, data, out_dir)
    for mode in MODES:
        s = summary[mode]
        if s['runs']:
            print(f'{mode}: take {s["take_s_median"] * 1e3:.1f} ms (median of {s["runs"]}); '
                  f'largest timer interval around it {s["max_timer_interval_s_median"] * 1e3:.1f}'
                  f' ms (median), {s["max_timer_interval_s_max"] * 1e3:.1f} ms (max)')
    print(f'written {path.name}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line (``--one MODE`` is one measurement, in its own process)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--points', type=int, default=200_000, help='points of the large message')
    ap.add_argument('--domain', type=int, default=187, help='ROS_DOMAIN_ID of the runs')
    ap.add_argument('--repeats', type=int, default=3, help='runs of each mode')
    ap.add_argument('--out-dir', type=Path, default=None, help='results directory')
    ap.add_argument('--one', choices=MODES, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one is not None:
        print(json.dumps(one(a.one, a.points, a.domain)), flush=True)
        return 0
    run(a.points, a.domain, a.repeats, a.out_dir)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
