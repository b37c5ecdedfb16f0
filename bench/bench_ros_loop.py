"""
The ROS control loop over DDS: highest control rate held, odometry-to-command latency.

``sim_robot``, ``smc_controller`` and ``reference_publisher`` run as separate
processes on localhost (a private domain of 120-139), with ``dt`` = 1 / rate
in the three of them. A raw probe in this process records the middleware
receive time of every ``odom`` and ``wheel_torques`` message, and the
odometry stamp each command answers (``layout.dim[1].label``). A rate is
*held* when fewer than 1 % of the control periods of the window have no
command. The latency is the command's arrival minus the header stamp of the
odometry it answers.

Then, at 100 Hz and at the highest rate held, the same loop with the
prototype controller of ``bench/proto_controller.py`` (control step on the
odometry's arrival instead of the timer; EventsExecutor) and a cProfile of
the controller and the robot as they are.

Run: ``python bench/bench_ros_loop.py [--quick] [--out-dir DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import pstats
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import ros_common as rc  # type: ignore[import-not-found]  # noqa: E402

DOMAIN = 121
RATES = (100, 200, 500, 1000)
MISSED_LIMIT = 0.01            # fewer than 1 % of the periods missed
GOAL_RATE_HZ = 500
GOAL_P99_MS = 2.0
PROTO = str(rc.BENCH_DIR / 'proto_controller.py')
VARIANTS = {   # name -> (controller target, environment of the controller)
    'node (timer, SingleThreaded)': ('smc_tracker.ros.controller_node', {}),
    'proto: odom-triggered': (PROTO, {'SMC_PROTO_TRIGGER': 'odom'}),
    'proto: odom-triggered + EventsExecutor': (PROTO, {'SMC_PROTO_TRIGGER': 'odom',
                                                       'SMC_PROTO_EXECUTOR': 'events'}),
}
BASELINE = 'node (timer, SingleThreaded)'


def run_loop(rate_hz: float, seconds: float, log_dir: Path, variant: str = BASELINE,
             warmup: float = 1.0, profile: bool = False, domain: int = DOMAIN
             ) -> dict[str, Any]:
    """Run the three nodes at ``rate_hz`` and measure ``seconds`` of the loop."""
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    dt = 1.0 / rate_hz
    target, env = VARIANTS[variant]
    load_before = rc.load_average()
    prof = {n: (log_dir / f'{n}.prof' if profile else None)
            for n in ('smc_controller', 'sim_robot')}
    with rc.Probe(domain) as probe, rc.NodeProcs(domain, log_dir) as procs:
        odom = probe.watch('/odom', Odometry, rc.odom_stamp_ns)
        cmds = probe.watch('/wheel_torques', Float64MultiArray, rc.torque_stamp_ns)
        procs.start('smc_controller', target, {'dt': dt}, env_extra=env,
                    profile_to=prof['smc_controller'] if target != PROTO else None)
        procs.start('reference_publisher', 'smc_tracker.ros.reference_node',
                    {'dt': dt, 'duration': 1000.0, 'trajectory': 'circle'})
        procs.start('sim_robot', 'smc_tracker.ros.robot_node', {'dt': dt},
                    profile_to=prof['sim_robot'])
        started = probe.spin_until(lambda: len(cmds) >= 20 or bool(procs.dead()), 60.0)
        if not started or procs.dead():
            tails = {n: procs.log_tail(n) for n, _ in procs.procs}
            msg = f'loop at {rate_hz} Hz did not start: dead {procs.dead()}; logs {tails}'
            raise RuntimeError(msg)
        probe.spin_for(warmup)
        t0 = time.time_ns()
        probe.spin_for(seconds)
        t1 = time.time_ns()
        codes = procs.stop(names=['sim_robot'])
        codes.update(procs.stop())
        probe.drain(0.3)
    stats = rc.loop_stats(odom, cmds, dt, (t0, t1))
    out = {'rate_hz': rate_hz, 'dt_s': dt, 'variant': variant, 'seconds': seconds,
           'held': stats['missed_fraction'] < MISSED_LIMIT, **stats,
           'exit_codes': codes, 'load_before': load_before, 'load_after': rc.load_average()}
    if profile:
        out['profile'] = {n: _profile_top(p) for n, p in prof.items() if p is not None}
    return out


def _profile_top(path: Path, top: int = 12) -> list[dict[str, Any]]:
    """Top functions by own time of a cProfile dump (share of the busy time: not in wait)."""
    if not path.is_file():
        return []
    st = pstats.Stats(str(path))
    raw: Any = st.stats  # type: ignore[attr-defined]
    idle = {k for k in raw if 'rclpy_pybind11.wait' in k[2]}
    total = sum(v[2] for k, v in raw.items() if k not in idle) or 1.0
    rows = [{'function': f'{Path(f).name}:{ln}({fn})', 'calls': int(nc), 'tottime_s': tt,
             'cumtime_s': ct, 'share': tt / total}
            for (f, ln, fn), (_cc, nc, tt, ct, _c) in raw.items() if (f, ln, fn) not in idle]
    rows.sort(key=lambda r: -r['tottime_s'])
    return rows[:top]


def _row(r: dict[str, Any]) -> list[Any]:
    lat = r['latency_ms']
    return [r['variant'], int(r['rate_hz']), r['command_rate_hz'], r['odometry_rate_hz'],
            100 * r['missed_fraction'], 100 * r['late_gap_fraction'],
            100 * r['odometry_unanswered_fraction'], lat['p50'], lat['p99'], lat['max'],
            r['odom_transport_ms']['p50'], r['odom_arrival_to_command_ms']['p50'],
            'yes' if r['held'] else 'no', f'{r["load_before"][0]}/{r["load_after"][0]}']


HEADERS = ['controller', 'rate Hz', 'cmd/s', 'odom/s', 'missed %', 'gaps>1.5dt %',
           'odom unanswered %', 'lat p50 ms', 'lat p99 ms', 'lat max ms',
           'odom transport p50 ms', 'odom arrival->cmd p50 ms', 'held', 'load 1 min before/after']


def run(quick: bool = False, out_dir: Path | None = None, seconds: float | None = None,
        rates: tuple[float, ...] | None = None) -> dict[str, Any]:
    """Sweep the rates, then the prototypes at 100 Hz and at the highest rate held."""
    secs = seconds if seconds is not None else (1.5 if quick else 5.0)
    rates = rates if rates is not None else ((100.0,) if quick else RATES)
    tmp = Path(tempfile.mkdtemp(prefix='bench_ros_loop_'))
    sweep = []
    for rate in rates:
        r = run_loop(rate, secs, tmp / f'sweep_{int(rate)}')
        sweep.append(r)
        print(common.table(HEADERS, [_row(r)]), flush=True)
    held = [r['rate_hz'] for r in sweep if r['held']]
    max_held = max(held) if held else None
    at = sorted({100.0, max_held} if max_held else {100.0})
    proto_rows = []
    for rate in ([] if quick else at):
        for variant in VARIANTS:
            if variant == BASELINE:
                continue
            r = run_loop(rate, secs, tmp / f'proto_{int(rate)}_{len(proto_rows)}', variant)
            proto_rows.append(r)
            print(common.table(HEADERS, [_row(r)]), flush=True)
    # the prototype sweep above the baseline's maximum: what rate does the fix hold?
    proto_sweep = []
    best = list(VARIANTS)[-1]
    for rate in ([] if quick else [x for x in RATES if max_held is None or x > max_held]):
        r = run_loop(rate, secs, tmp / f'proto_sweep_{int(rate)}', best)
        proto_sweep.append(r)
        print(common.table(HEADERS, [_row(r)]), flush=True)
    prof_rate = 100.0 if quick else float(max_held or 100.0)
    prof = run_loop(prof_rate, secs, tmp / 'profile', BASELINE, profile=True)
    at_max = next((r for r in sweep if r['rate_hz'] == max_held), None)
    p99_max = at_max['latency_ms']['p99'] if at_max else float('nan')
    proto_held = [r['rate_hz'] for r in proto_sweep + proto_rows
                  if r['held'] and r['variant'] == best] + ([max_held] if max_held else [])
    goal = {'rate_hz': GOAL_RATE_HZ, 'p99_ms': GOAL_P99_MS,
            'max_rate_held_hz': max_held,
            'p99_ms_at_100hz': next((r['latency_ms']['p99'] for r in sweep
                                     if r['rate_hz'] == 100.0), float('nan')),
            'p99_ms_at_max': p99_max,
            'rate_met': bool(max_held is not None and max_held >= GOAL_RATE_HZ),
            'latency_met': bool(max_held is not None and max_held >= GOAL_RATE_HZ
                                and p99_max < GOAL_P99_MS),
            'prototype_max_rate_held_hz': max(proto_held) if proto_held else None}
    goal['met'] = goal['rate_met'] and goal['latency_met']
    data = {'goal': goal,
            'settings': {'rates_hz': list(rates), 'seconds_per_run': secs, 'warmup_s': 1.0,
                         'missed_limit': MISSED_LIMIT, 'domain_id': DOMAIN, 'quick': quick,
                         'trajectory': 'circle', 'controller': 'smc/proposed (config)',
                         'latency': 'command middleware receive time - answered odom stamp'},
            'sweep': sweep, 'prototypes': proto_rows, 'prototype_sweep': proto_sweep,
            'profile': {'rate_hz': prof_rate, 'run': {k: v for k, v in prof.items()
                                                      if k != 'profile'},
                        'top': prof.get('profile', {})}}
    path = common.write_json('ros_loop', data, out_dir)
    print('\n## ROS control loop (all runs)')
    print(common.table(HEADERS, [_row(r) for r in sweep + proto_rows + proto_sweep]))
    for node, rows in data['profile']['top'].items():
        print(f'\n### cProfile {node} at {prof_rate:.0f} Hz (own time, share of busy time)')
        print(common.table(['function', 'calls', 'tottime s', 'share %'],
                           [[x['function'], x['calls'], x['tottime_s'], 100 * x['share']]
                            for x in rows[:8]]))
    print(f'\nmax rate held {max_held} Hz (goal {GOAL_RATE_HZ}): '
          f'{"MET" if goal["rate_met"] else "NOT MET"}; p99 at max {p99_max:.2f} ms '
          f'(goal < {GOAL_P99_MS}): {"MET" if goal["latency_met"] else "NOT MET"}')
    print(f'wrote {path}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--quick``, ``--out-dir``, ``--seconds``, ``--rates``."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='one short run at 100 Hz')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--seconds', type=float, default=None, help='measured seconds per run')
    ap.add_argument('--rates', type=float, nargs='*', default=None, help='rates to sweep [Hz]')
    a = ap.parse_args(argv)
    run(a.quick, a.out_dir, a.seconds, tuple(a.rates) if a.rates else None)
    return 0


if __name__ == '__main__':
    sys.exit(main())
