"""
Scale out: N robots on one DDS graph at 100 Hz, each in its own namespace with its three nodes.

Robot k runs ``sim_robot``, ``smc_controller`` and ``reference_publisher``
in namespace ``/r<k>`` (3 N processes, one domain of 160-179, localhost).
One raw probe records every robot's ``odom`` and ``wheel_torques`` with the
middleware receive times; per robot: the command rate held, the missed
periods and the odometry-to-command latency (as ``bench_ros_loop.py``). The
CPU time of all node processes over the window shows how much of the 2 cores
the graph needs.

Run: ``python bench/bench_scale.py [--quick] [--out-dir DIR] [--robots 1 4 16] [--timer]``
(``--warmup S``: seconds of running before the window, 1 s by default;
``--reference-seconds S``: the circle's duration, 1000 s by default).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ros_loop  # type: ignore[import-not-found]  # noqa: E402
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402
import ros_common as rc  # type: ignore[import-not-found]  # noqa: E402

DOMAIN = 163
RATE_HZ = 100.0
ROBOTS = (1, 4, 16)


WARMUP_S = 1.0   # [s] between the start-up and the measured window


def run_scale(n: int, seconds: float, work: Path, variant: str = bench_ros_loop.BASELINE,
              rate_hz: float = RATE_HZ, domain: int | None = None,
              warmup: float = WARMUP_S, reference_s: float = bench_ros_loop.REFERENCE_S
              ) -> dict[str, Any]:
    """Run ``n`` namespaced robots at ``rate_hz``; per-robot loop statistics."""
    domain = DOMAIN if domain is None else domain
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    dt = 1.0 / rate_hz
    extra = bench_ros_loop.VARIANTS[variant]
    work.mkdir(parents=True, exist_ok=True)
    params_file = rc.namespaced_config(work / 'params.yaml')
    load_before = rc.load_average()
    t_start = time.monotonic()
    with rc.Probe(domain) as probe, rc.NodeProcs(domain, work / f'logs_{n}',
                                                 params_file) as procs:
        boxes = {}
        for k in range(n):
            ns = f'r{k}'
            boxes[ns] = (probe.watch(f'/{ns}/odom', Odometry, rc.odom_stamp_ns),
                         probe.watch(f'/{ns}/wheel_torques', Float64MultiArray,
                                     rc.torque_stamp_ns))
            procs.start(f'{ns}_smc_controller', bench_ros_loop.CONTROLLER,
                        {'dt': dt, **extra}, ns=ns)
            procs.start(f'{ns}_reference_publisher', 'smc_tracker.ros.reference_node',
                        {'dt': dt, 'duration': reference_s, 'trajectory': 'circle'}, ns=ns)
            procs.start(f'{ns}_sim_robot', 'smc_tracker.ros.robot_node', {'dt': dt}, ns=ns)
        ok = probe.spin_until(lambda: all(len(c) >= 20 for _o, c in boxes.values())
                              or bool(procs.dead()), 120.0 + 5.0 * n)
        if not ok or procs.dead():
            waiting = [ns for ns, (_o, c) in boxes.items() if len(c) < 20]
            msg = (f'{n} robots did not all start: no commands from {waiting}, dead '
                   f'{procs.dead()}')
            raise RuntimeError(msg)
        startup_s = time.monotonic() - t_start
        probe.spin_for(warmup)
        (t0, t1), cpu0, cpu1 = procs.measure_window(probe, seconds)
        procs.stop(names=[name for name, _ in procs.procs if name.endswith('sim_robot')])
        codes = procs.stop()
        probe.drain(0.3)
    wall = (t1 - t0) / 1e9
    per_robot = []
    for ns, (odom, cmds) in boxes.items():
        st = rc.loop_stats(odom, cmds, dt, (t0, t1))
        per_robot.append({'robot': ns, **st, 'held': st['missed_fraction'] < 0.01})
    cpu = {kind: sum(cpu1[p] - cpu0.get(p, cpu1[p]) for p in cpu1 if p.endswith(kind)) / wall
           for kind in ('smc_controller', 'sim_robot', 'reference_publisher')}
    p50 = [r['latency_ms']['p50'] for r in per_robot]
    p99 = [r['latency_ms']['p99'] for r in per_robot]
    missed = [r['missed_fraction'] for r in per_robot]
    return {'robots': n, 'processes': 3 * n, 'variant': variant, 'rate_hz': rate_hz,
            'seconds': seconds, 'startup_s': startup_s, 'per_robot': per_robot,
            'robots_held': sum(r['held'] for r in per_robot),
            'worst_missed_fraction': max(missed),
            'median_missed_fraction': float(np.median(missed)),
            'mean_command_rate_hz': float(np.mean([r['command_rate_hz'] for r in per_robot])),
            'min_command_rate_hz': float(min(r['command_rate_hz'] for r in per_robot)),
            'latency_p50_ms_median_over_robots': float(np.median(p50)),
            'latency_p99_ms_median_over_robots': float(np.median(p99)),
            'latency_p99_ms_worst_robot': float(max(p99)),
            'cpu_cores_used': {**cpu, 'total': sum(cpu.values())},
            'exit_codes_nonzero': {k: v for k, v in codes.items() if v not in (0, -2)},
            'load_before': load_before, 'load_after': rc.load_average()}


SUMMARY = ['robots', 'processes', 'controller', 'robots held', 'mean cmd/s', 'min cmd/s',
           'worst missed %', 'lat p50 ms (median robot)', 'lat p99 ms (median robot)',
           'lat p99 ms (worst robot)', 'CPU cores used', 'start-up s', 'load before/after']
PER_ROBOT = ['robots', 'robot', 'cmd/s', 'odom/s', 'missed %', 'odom unanswered %',
             'lat p50 ms', 'lat p99 ms', 'held']


def _summary_row(r: dict[str, Any]) -> list[Any]:
    return [r['robots'], r['processes'], r['variant'], f'{r["robots_held"]}/{r["robots"]}',
            r['mean_command_rate_hz'], r['min_command_rate_hz'],
            100 * r['worst_missed_fraction'], r['latency_p50_ms_median_over_robots'],
            r['latency_p99_ms_median_over_robots'], r['latency_p99_ms_worst_robot'],
            r['cpu_cores_used']['total'], r['startup_s'],
            f'{r["load_before"][0]}/{r["load_after"][0]}']


def _robot_rows(r: dict[str, Any]) -> list[list[Any]]:
    return [[r['robots'], x['robot'], x['command_rate_hz'], x['odometry_rate_hz'],
             100 * x['missed_fraction'], 100 * x['odometry_unanswered_fraction'],
             x['latency_ms']['p50'], x['latency_ms']['p99'], 'yes' if x['held'] else 'no']
            for x in r['per_robot']]


def run(quick: bool = False, out_dir: Path | None = None, seconds: float | None = None,
        robots: tuple[int, ...] | None = None, timer: bool = False,
        warmup: float = WARMUP_S, reference_s: float = bench_ros_loop.REFERENCE_S
        ) -> dict[str, Any]:
    """
    Run each N; with ``timer``, the largest N again with ``trigger: timer``.

    ``warmup`` [s] before each window; ``reference_s``: the circle's duration.
    """
    secs = seconds if seconds is not None else (1.5 if quick else 3.0)
    robots = robots if robots is not None else ((1, 2) if quick else ROBOTS)
    work = Path(tempfile.mkdtemp(prefix='bench_scale_'))
    rows = []
    for n in robots:
        r = run_scale(n, secs, work / f'n{n}', warmup=warmup, reference_s=reference_s)
        rows.append(r)
        print(common.table(SUMMARY, [_summary_row(r)]), flush=True)
    if timer and not quick:
        r = run_scale(max(robots), secs, work / f'n{max(robots)}_timer',
                      bench_ros_loop.COMPARE, warmup=warmup, reference_s=reference_s)
        rows.append(r)
        print(common.table(SUMMARY, [_summary_row(r)]), flush=True)
    goal = {'rate_hz': RATE_HZ,
            'all_robots_held': {f'{r["robots"]} {r["variant"]}': r['robots_held'] == r['robots']
                                for r in rows}}
    goal['met'] = all(goal['all_robots_held'].values())
    data = {'goal': goal, 'settings': {'robots': list(robots), 'rate_hz': RATE_HZ,
                                       'seconds_per_run': secs, 'domain_id': DOMAIN,
                                       'trajectory': 'circle', 'quick': quick},
            'rows': rows}
    if warmup != WARMUP_S or reference_s != bench_ros_loop.REFERENCE_S:
        data['settings'].update(warmup_s=warmup, reference_s=reference_s)
    path = common.write_json('scale', data, out_dir)
    print('\n## Scale out at 100 Hz')
    print(common.table(SUMMARY, [_summary_row(r) for r in rows]))
    print('\n### Per robot')
    print(common.table(PER_ROBOT, [x for r in rows for x in _robot_rows(r)]))
    print(f'wrote {path}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line: the quick run, the output folder, the sizes of the runs, the variant."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='1 and 2 robots, short runs')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--seconds', type=float, default=None, help='measured seconds per run')
    ap.add_argument('--robots', type=int, nargs='*', default=None, help='robot counts')
    ap.add_argument('--timer', action='store_true',
                    help='run the largest N again with the controller on trigger: timer')
    ap.add_argument('--warmup', type=float, default=WARMUP_S,
                    help='seconds between the start-up and the measured window')
    ap.add_argument('--reference-seconds', type=float, default=bench_ros_loop.REFERENCE_S,
                    help="the reference circle's duration (longer than the run)")
    a = ap.parse_args(argv)
    run(a.quick, a.out_dir, a.seconds, tuple(a.robots) if a.robots else None, a.timer,
        a.warmup, a.reference_seconds)
    return 0


if __name__ == '__main__':
    sys.exit(main())
