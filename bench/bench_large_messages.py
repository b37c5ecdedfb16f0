"""
Benchmark: the controller's command stream while a large trajectory arrives (real time).

The controller (``trigger: odom``, torque output) tracks a circle against the
simulated robot, both at 100 Hz in real time; after a few seconds another
process publishes one ``trajectory`` of N points (default 200,000, over
``max_trajectory_points``: refused from its bytes) on a second writer. A
probe in this process records the wall arrival time of every odometry and
command message; the result is the largest gap between commands after the
publication, as a multiple of the control period and against the largest
gap before it and the largest odometry gap after it (same run: the machine's
own jitter). A command gap the odometry does not share is the controller's.

With ``--runs N`` it alternates N runs with the controller's trajectory
readers on the controller's own participant (``intake_participant: false``,
the baseline) and N on their own (the default), in one results file.

Run: ``python bench/bench_large_messages.py [--points N] [--domain ID] [--wait S]
[--runs N] [--intake own|node] [--trigger odom|timer] [--name NAME]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402
from smc_tracker.launcher.processes import (node_command, NodeProcess,  # noqa: E402
                                            start_node_process, stop_in_groups)
from smc_tracker.launcher.system import check_rt_priority, fifo_preexec  # noqa: E402

NAME = 'large_messages'
CONFIG = common.REPO / 'config' / 'smc_tracker.yaml'
DT = 0.01   # [s] the config's control period


def trajectory_cdr(n: int) -> bytes:
    """Serialize a MultiDOFJointTrajectory of ``n`` points (x = k mm, 10 ms apart)."""
    from smc_tracker.wire import cdr
    w = cdr._CdrWriter()
    w._put(cdr._II.pack(0, 0))
    w.string('odom')
    w.u32(0)
    w.u32(n)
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


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONPATH'] = str(common.REPO) + os.pathsep + env.get('PYTHONPATH', '')
    return env


def publish(points: int, delay: float) -> None:
    """Build the message, wait ``delay`` s, publish it, print when, stay 15 s (helper mode)."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    raw = trajectory_cdr(points)
    rclpy.init()
    node = rclpy.create_node('large_trajectory_publisher')
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(MultiDOFJointTrajectory, 'trajectory', qos)
    time.sleep(delay)
    print(f'published {time.monotonic()!r}', flush=True)
    pub.publish(raw)
    end = time.monotonic() + 15.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.shutdown()


def run(points: int, domain: int, wait: float, out_dir: Path | None = None,
        name: str = NAME, trigger: str | None = None,
        intake_participant: bool = True, rt_priority: int = 0) -> dict[str, Any]:
    """One run; writes ``<name>.json`` (default ``large_messages.json``)."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from smc_tracker.core.references import Circle
    from smc_tracker.core.trajectory import from_reference
    from smc_tracker.wire import encode
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    env = _env(domain)
    check_rt_priority(rt_priority)
    if rt_priority:   # the probe too: its arrival times are the measurement
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
    logs = Path(tempfile.mkdtemp(prefix='large_messages_logs_'))

    def start(name: str, module: str, params: dict[str, Any] | None = None) -> NodeProcess:
        return start_node_process(name, node_command(module, [CONFIG], params), env,
                                  logs / f'{name}.log', preexec=fifo_preexec(rt_priority))

    params: dict[str, Any] = {'intake_participant': intake_participant}
    if trigger is not None:
        params['trigger'] = trigger
    procs = [start('smc_controller', 'smc_tracker.ros.controller_node', params)]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    probe = rclpy.create_node('large_messages_probe', context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(probe)
    cmds: list[float] = []
    odom: list[float] = []
    probe.create_subscription(Float64MultiArray, 'wheel_torques',
                              lambda m: cmds.append(time.monotonic()), 1000)
    probe.create_subscription(Odometry, 'odom', lambda m: odom.append(time.monotonic()), 1000)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = probe.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
    pub.publish(encode.trajectory_to_msg(from_reference(Circle(), 120.0, 0.05), 0, 'odom'))
    helper = None
    t_pub = float('nan')
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and pub.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.05)
        procs.append(start('sim_robot', 'smc_tracker.ros.robot_node', {'max_duration': 60.0}))
        end = time.monotonic() + 60.0   # tracking first: 3 s of commands
        while time.monotonic() < end and len(cmds) < 300:
            executor.spin_once(timeout_sec=0.01)
        helper = subprocess.Popen([sys.executable, __file__, '--publish', str(points),
                                   '--delay', '3.0'], env=env, stdout=subprocess.PIPE, text=True)
        assert helper.stdout is not None
        os.set_blocking(helper.stdout.fileno(), False)
        line = ''
        end = time.monotonic() + 120.0
        while time.monotonic() < end and not line.startswith('published'):
            executor.spin_once(timeout_sec=0.01)
            line += helper.stdout.readline() or ''
        t_pub = float(line.split()[1])
        end = time.monotonic() + wait
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        if helper is not None:
            helper.kill()
            helper.wait()
        stop_in_groups([[p.proc for p in procs]], 20.0)
        outs = [p.log.read_text(errors='replace') for p in procs]
        probe.destroy_node()
        rclpy.shutdown(context=ctx)
    c, o = np.array(cmds), np.array(odom)
    after, before = c[c > t_pub], c[(c <= t_pub) & (c > t_pub - 3.0)]
    gap_after = float(np.max(np.diff(after))) if len(after) > 1 else float('nan')
    gap_at = (float(after[int(np.argmax(np.diff(after)))] - t_pub) if len(after) > 1
              else float('nan'))
    gap_before = float(np.max(np.diff(before))) if len(before) > 1 else float('nan')
    oa = o[o > t_pub]
    odom_gap = float(np.max(np.diff(oa))) if len(oa) > 1 else float('nan')
    refused = [ln for ln in outs[0].splitlines() if 'trajectory refused' in ln]
    data = {
        'settings': {'points': points, 'dt_s': DT, 'wait_after_s': wait,
                     'trigger': trigger or 'odom (config default)',
                     'intake_participant': intake_participant, 'domain_id': domain,
                     'rt_priority': rt_priority},
        'refusal_log_lines': len(refused),
        'commands_after': int(len(after)),
        'max_command_gap_after_s': gap_after,
        'max_command_gap_after_periods': gap_after / DT,
        'max_command_gap_starts_after_publication_s': gap_at,
        'max_command_gap_before_s': gap_before,
        'max_odometry_gap_after_s': odom_gap,
        'median_command_gap_after_s': float(np.median(np.diff(after))) if len(after) > 1
        else float('nan'),
    }
    path = common.write_json(name, data, out_dir)
    print(f'{points} points: {len(refused)} refusal line(s); largest command gap after the '
          f'publication {gap_after * 1e3:.1f} ms ({gap_after / DT:.1f} periods), before '
          f'{gap_before * 1e3:.1f} ms; largest odometry gap after {odom_gap * 1e3:.1f} ms; '
          f'written {path.name}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line (``--publish`` is the helper process's mode)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--points', type=int, default=200_000, help='points of the large message')
    ap.add_argument('--domain', type=int, default=186, help='ROS_DOMAIN_ID of the run')
    ap.add_argument('--wait', type=float, default=20.0, help='seconds recorded after it')
    ap.add_argument('--out-dir', type=Path, default=None, help='results directory')
    ap.add_argument('--name', default=NAME, help='results file name (without .json)')
    ap.add_argument('--trigger', choices=('odom', 'timer'), default=None,
                    help="the controller's trigger (default: the config's)")
    ap.add_argument('--intake', choices=('own', 'node'), default='own',
                    help="the controller's trajectory readers on a participant of their own "
                         "(intake_participant true, the default) or on the node's")
    ap.add_argument('--runs', type=int, default=0,
                    help='compare: this many runs of each --intake, alternated, one results '
                         'file with every run and the medians')
    ap.add_argument('--rt-priority', type=int, default=0,
                    help='SCHED_FIFO priority of the controller, the robot and the probe '
                         '(0: normal scheduling; the publisher of the large message keeps it)')
    ap.add_argument('--publish', type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument('--delay', type=float, default=3.0, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.publish is not None:
        publish(a.publish, a.delay)
        return 0
    if a.runs > 0:
        compare(a.points, a.domain, a.wait, a.runs, a.out_dir, a.name, a.trigger, a.rt_priority)
        return 0
    run(a.points, a.domain, a.wait, a.out_dir, a.name, a.trigger, a.intake == 'own',
        a.rt_priority)
    return 0


def compare(points: int, domain: int, wait: float, runs: int, out_dir: Path | None,
            name: str, trigger: str | None, rt_priority: int = 0) -> dict[str, Any]:
    """Run ``runs`` times with the readers on the node's participant, then their own."""
    keys = ('max_command_gap_after_s', 'max_command_gap_before_s', 'max_odometry_gap_after_s')
    per: dict[str, list[dict[str, Any]]] = {'node': [], 'own': []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(runs):
            for mode in ('node', 'own'):
                d = run(points, domain, wait, Path(tmp), 'one', trigger, mode == 'own',
                        rt_priority)
                per[mode].append({k: d[k] for k in ('refusal_log_lines', *keys)})
    summary = {mode: {f'{k}_median': float(np.median([r[k] for r in rs])) for k in keys}
               | {'max_command_gap_after_s_max': max(r['max_command_gap_after_s'] for r in rs),
                  'runs_within_two_periods': sum(r['max_command_gap_after_s'] <= 2 * DT
                                                 for r in rs)}
               for mode, rs in per.items()}
    data = {'settings': {'points': points, 'dt_s': DT, 'wait_after_s': wait, 'runs': runs,
                         'trigger': trigger or 'odom (config default)', 'domain_id': domain,
                         'rt_priority': rt_priority},
            'summary': summary, 'runs': per}
    path = common.write_json(name, data, out_dir)
    for mode, sm in summary.items():
        gap_median = sm['max_command_gap_after_s_median'] * 1e3
        gap_max = sm['max_command_gap_after_s_max'] * 1e3
        within = sm['runs_within_two_periods']
        print(f'readers on the {mode} participant: command gap after median '
              f'{gap_median:.1f} ms, max {gap_max:.1f} ms, {within} of {runs} within two periods')
    print(f'written {path.name}')
    return data


if __name__ == '__main__':
    raise SystemExit(main())
