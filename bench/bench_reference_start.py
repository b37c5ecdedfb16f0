"""
One start for every form of the reference, measured from outside the package (real time).

The package's ``reference_publisher`` and ``smc_controller`` (cmd_vel mode)
drive an independent 50 Hz kinematic unicycle (``test/support/independent_unicycle.py``,
written without the package) around the 1 m/s circle (radius 2 m, 20 s);
an independent recorder in this process (plain rclpy, its own message
parsing and interpolation, no package code) compares every odometry pose
with

- the ``reference`` stream interpolated at the odometry stamp (cubic Hermite
  between the two points around it, the tangents from (v_r, theta_r)), and
- the trajectory the controller announces on ``active_trajectory``, at the
  odometry stamp minus its start stamp (the same interpolation between its
  points).

Printed and written to ``bench/results/reference_start.json``: per
``start_mode`` (odom, time, immediate) and run, the RMS position error over
the second half of the circle against each, their difference, and the
stream's start (stamp - time_from_start) minus the announced start. The
nodes are started robot first, then the controller, then the reference
publisher (so ``immediate`` starts with the robot ready; ``time`` starts 3 s
after the publisher's launch). Localhost only, on one private domain.

    python bench/bench_reference_start.py [--runs 5] [--domain 181] [--quick] [--out-dir DIR]

About 30 s a run (15 runs: 8 minutes). ``--quick``: one run of ``odom`` on
a 6 s circle (a smoke run; its numbers are not the measurement).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any, Sequence

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
import common  # type: ignore[import-not-found]  # noqa: E402
from smc_tracker.launcher.processes import (node_command, start_node_process,  # noqa: E402
                                            stop_in_groups)

NS = 1_000_000_000
MODES = ('odom', 'time', 'immediate')
SPEED = 1.0        # [m/s] of the circle
RADIUS = 2.0       # [m]
DURATION = 20.0    # [s] of the circle
RESULTS = REPO / 'bench' / 'results'


# the recorder's own arithmetic (no package code) --------------------------------------------

def yaw(q: Any) -> float:
    """Yaw [rad] of a geometry_msgs Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def point_of(pt: Any) -> tuple[float, float, float, float]:
    """(x [m], y [m], theta [rad], v [m/s]) of a MultiDOFJointTrajectoryPoint."""
    tr = pt.transforms[0]
    v = pt.velocities[0].linear.x if len(pt.velocities) else 0.0
    return tr.translation.x, tr.translation.y, yaw(tr.rotation), v


def hermite(t0: float, p0: tuple[float, ...], t1: float, p1: tuple[float, ...],
            t: float) -> tuple[float, float]:
    """Cubic Hermite (x, y) at ``t`` between two points, tangents v (cos theta, sin theta)."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    out = []
    for axis, trig in ((0, math.cos), (1, math.sin)):
        d0 = p0[3] * trig(p0[2])
        d1 = p1[3] * trig(p1[2])
        out.append(h00 * p0[axis] + h10 * h * d0 + h01 * p1[axis] + h11 * h * d1)
    return out[0], out[1]


def interpolate_at(times: list[float], pts: list[tuple[float, ...]],
                   t: float) -> tuple[float, float] | None:
    """(x, y) at ``t`` between the samples around it (None outside them)."""
    import bisect
    i = bisect.bisect_right(times, t) - 1
    if i < 0 or i >= len(times) - 1:
        return None
    if t == times[i]:
        return pts[i][0], pts[i][1]
    return hermite(times[i], pts[i], times[i + 1], pts[i + 1], t)


def rms(values: list[float]) -> float:
    """Root mean square (nan for none)."""
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else math.nan


# one run ----------------------------------------------------------------------------------

def _env(domain: int, repo: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'PYTHONUNBUFFERED': '1'})
    env.pop('ROS_STATIC_PEERS', None)
    pp = env.get('PYTHONPATH', '')
    env['PYTHONPATH'] = str(repo) + (os.pathsep + pp if pp else '')
    return env


def _node(module: str, params: dict[str, Any], repo: Path) -> list[str]:
    return node_command(module, [repo / 'config' / 'smc_tracker.yaml'], params)


def _start(cmd: list[str], env: dict[str, str], log: Path, repo: Path) -> subprocess.Popen:
    return start_node_process(Path(log).stem, cmd, env, log, cwd=repo).proc


def _stop(procs: list[subprocess.Popen]) -> list[int]:
    stop_in_groups([procs])
    return [int(p.returncode) for p in procs]


def run_once(mode: str, domain: int, logs: Path, repo: Path = REPO,
             duration: float = DURATION) -> dict[str, Any]:
    """One circle run with ``start_mode`` ``mode`` (the nodes of ``repo``); the numbers."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    env = _env(domain, repo)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('independent_recorder', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    odom: list[tuple[int, float, float]] = []
    stream: list[tuple[int, int, tuple[float, float, float, float]]] = []
    active: list[Any] = []

    def on_odom(m: Any) -> None:
        p = m.pose.pose.position
        odom.append((m.header.stamp.sec * NS + m.header.stamp.nanosec, p.x, p.y))

    def on_ref(m: Any) -> None:
        pt = m.points[0]
        tfs = pt.time_from_start.sec * NS + pt.time_from_start.nanosec
        stream.append((m.header.stamp.sec * NS + m.header.stamp.nanosec, tfs, point_of(pt)))

    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(Odometry, 'odom', on_odom, deep)
    node.create_subscription(MultiDOFJointTrajectory, 'reference', on_ref, deep)
    node.create_subscription(MultiDOFJointTrajectory, 'active_trajectory', active.append,
                             latched)

    def spin_until(cond: Any, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            ex.spin_once(timeout_sec=0.02)
        return cond()

    procs: list[subprocess.Popen] = []
    try:
        robot = [sys.executable, str(REPO / 'test' / 'support' / 'independent_unicycle.py'),
                 '--stamped',
                 '--rate', '50.0', '--x', repr(RADIUS), '--y', '0.0', '--theta',
                 repr(math.pi / 2)]
        procs.append(_start(robot, env, logs / f'robot-{mode}.log', repo))
        assert spin_until(lambda: bool(odom), 60.0), 'no odometry'
        procs.append(_start(_node('smc_tracker.ros.controller_node',
                                  {'output_mode': 'cmd_vel', 'cmd_vel_type': 'stamped'}, repo),
                            env, logs / f'controller-{mode}.log', repo))
        assert spin_until(lambda: node.count_subscribers('trajectory') >= 1, 60.0), \
            'no controller'
        ref = {'trajectory': 'circle', 'circle.speed': SPEED, 'circle.radius': RADIUS,
               'circle.duration': duration, 'start_mode': mode}
        if mode == 'time':
            ref['start_time'] = time.time() + 3.0
        procs.append(_start(_node('smc_tracker.ros.reference_node', ref, repo), env,
                            logs / f'reference-{mode}.log', repo))
        assert spin_until(lambda: bool(active), 60.0), 'no active_trajectory'
        a = active[0]
        start = a.header.stamp.sec * NS + a.header.stamp.nanosec
        # until the end of the circle (odometry stamps) and 1 s more
        spin_until(lambda: bool(odom) and odom[-1][0] > start + int((duration + 1.0) * NS),
                   duration + 30.0)
    finally:
        codes = _stop(procs[::-1])
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    a = active[-1]
    start = a.header.stamp.sec * NS + a.header.stamp.nanosec
    traj_t = [(p.time_from_start.sec * NS + p.time_from_start.nanosec) / NS for p in a.points]
    traj_p = [point_of(p) for p in a.points]
    stream.sort(key=lambda s: s[0])
    st_t = [s / NS for s, _, _ in stream]
    st_p = [p for _, _, p in stream]
    origins = sorted({s - tfs for s, tfs, _ in stream})
    e_stream, e_active = [], []
    for stamp, x, y in odom:
        t = (stamp - start) / NS
        if not 0.5 * duration <= t <= duration:
            continue
        r_s = interpolate_at(st_t, st_p, stamp / NS)
        r_a = interpolate_at(traj_t, traj_p, t)
        if r_s is None or r_a is None:
            continue
        e_stream.append(math.hypot(x - r_s[0], y - r_s[1]))
        e_active.append(math.hypot(x - r_a[0], y - r_a[1]))
    rs, ra = rms(e_stream), rms(e_active)
    return {'start_mode': mode, 'samples': len(e_stream),
            'rms_vs_reference_mm': 1e3 * rs, 'rms_vs_active_trajectory_mm': 1e3 * ra,
            'difference_mm': 1e3 * abs(rs - ra),
            'stream_start_minus_announced_ms': [1e-6 * (o - start) for o in origins],
            'active_trajectory_messages': len(active), 'exit_codes': codes}


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``--runs`` circle runs per start_mode; print a table, write the results JSON."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--domain', type=int, default=181, help='ROS_DOMAIN_ID of the runs')
    ap.add_argument('--modes', nargs='+', default=list(MODES), choices=MODES)
    ap.add_argument('--quick', action='store_true', help='one odom run on a 6 s circle')
    ap.add_argument('--out-dir', type=Path, default=RESULTS, help='JSON directory')
    ap.add_argument('--repo', type=Path, default=REPO,
                    help='run the nodes of this checkout (a baseline); default this one')
    a = ap.parse_args(argv)
    runs_per_mode, modes, duration = a.runs, a.modes, DURATION
    if a.quick:
        runs_per_mode, modes, duration = 1, ['odom'], 6.0
    runs = []
    load_before = common.machine_info()['load_average_1_5_15']
    with tempfile.TemporaryDirectory(prefix='reference-start-') as tmp:
        for mode in modes:
            for i in range(runs_per_mode):
                r = run_once(mode, a.domain, Path(tmp), a.repo.resolve(), duration)
                r['run'] = i
                runs.append(r)
                print(json.dumps(r), flush=True)
    rows = []
    summary: dict[str, Any] = {}
    for mode in modes:
        mine = [r for r in runs if r['start_mode'] == mode]
        ok = [r['rms_vs_reference_mm'] < 3.0 and r['rms_vs_active_trajectory_mm'] < 3.0
              and r['difference_mm'] < 0.5 for r in mine]
        summary[mode] = {'runs': len(mine), 'runs_meeting_the_bound': sum(ok),
                         'rms_vs_reference_mm_max': max(r['rms_vs_reference_mm'] for r in mine),
                         'rms_vs_active_trajectory_mm_max': max(
                             r['rms_vs_active_trajectory_mm'] for r in mine),
                         'difference_mm_max': max(r['difference_mm'] for r in mine)}
        for r in mine:
            rows.append([mode, r['run'], r['rms_vs_reference_mm'],
                         r['rms_vs_active_trajectory_mm'], r['difference_mm'],
                         ', '.join(f'{o:.3f}' for o in r['stream_start_minus_announced_ms'])])
    print(common.table(['start_mode', 'run', 'RMS vs reference [mm]',
                        'RMS vs active_trajectory [mm]', 'difference [mm]',
                        'stream start - announced [ms]'], rows, 3))
    machine = common.machine_info()
    machine['load_average_1_5_15_before'] = load_before
    data = {'benchmark': 'reference_start',
            'command': ' '.join(['python', 'bench/bench_reference_start.py',
                                 *(argv if argv is not None else sys.argv[1:])]),
            'goal': 'the reference stream and active_trajectory, compared with the odometry '
                    'by an independent recorder, give the same RMS error (within 0.5 mm, '
                    'both below 3 mm) in every run, for every start_mode',
            'machine': machine,
            'settings': {'robot': 'test/support/independent_unicycle.py, 50 Hz, cmd_vel stamped',
                         'circle': {'speed_m_s': SPEED, 'radius_m': RADIUS,
                                    'duration_s': duration},
                         'window': 'second half of the circle',
                         'bound': 'both RMS < 3 mm and within 0.5 mm of each other',
                         'runs_per_mode': runs_per_mode, 'quick': a.quick},
            'summary': summary, 'runs': runs}
    a.out_dir.mkdir(parents=True, exist_ok=True)
    out = a.out_dir / 'reference_start.json'
    out.write_text(json.dumps(data, indent=2) + '\n')
    print(f'results: {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
