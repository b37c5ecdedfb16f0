"""
Tuned gains in the real-time nodes against their offline twin (the real-time criterion).

For each parameter file and each waypoint CSV: the offline run
(``smc-tracker simulate --config FILE --trajectory waypoints --waypoints CSV
--duration S --json``) and ``--runs`` real-time closed loops of the three nodes
(``smc-tracker run --config FILE --waypoints CSV --duration S --json --bag``,
free-running, the controller stepping on each odometry arrival), one after
the other, alternating the files. Per real-time run: the steady RMS position
error (``core.metrics``, the same key as offline) and its ratio to the
offline one; the 1-minute load average before and after; from the bag, the
odometry gaps (receive-time intervals above 15 ms and 50 ms; nominal 10 ms)
and the late commands: a command counts as late when the recorder received it
after the odometry that follows the one it answers (``wheel_torques`` carries
the stamp of the odometry it answers), i.e. the robot most likely stepped once
on the previous command. Receive times are the recorder's, so "late" is an
estimate, not the robot's own count.

Run: ``python bench/realtime_check.py [--config FILE ...] [--waypoints CSV ...]
[--runs 3] [--duration 17] [--domain-id 141] [--lockstep] [--rt-priority N]
[--hogs H] [--name NAME]``; writes ``bench/results/NAME.json`` (default
``realtime``). ``--hogs H`` runs H busy loops at normal priority beside the
runs (a loaded machine); ``--rt-priority N`` passes ``--rt-priority N`` to
``smc-tracker run`` (the control loop under SCHED_FIFO). DDS stays on localhost.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402

from smc_tracker.bag.access import make_typestore, open_reader  # noqa: E402
from smc_tracker.interface import STAMP_LABEL  # noqa: E402

REPO = common.REPO
DEFAULT_CONFIGS = ['docs/figures_tuning/smc_delays01/tuned.yaml',
                   'docs/figures_tuning/smc/tuned.yaml']
DEFAULT_WAYPOINTS = ['docs/figures_tuning/val_loop.csv', 'docs/figures_tuning/val_lane_change.csv']
KEY = 'steady_rms_position_error_m'
TOLERANCE = 0.20      # the criterion: within 20 % of the offline error


def _cli() -> list[str]:
    """Return the smc-tracker command of this interpreter's environment."""
    exe = Path(sys.executable).with_name('smc-tracker')
    return [str(exe)] if exe.exists() else [sys.executable, '-m', 'smc_tracker.cli']


def _load() -> float:
    """1-minute load average."""
    return os.getloadavg()[0]


def _metrics(cmd: list[str], out: Path, env: dict[str, str]) -> dict[str, Any]:
    """Run an smc-tracker command writing ``--json out`` and return the JSON."""
    proc = subprocess.run(cmd + ['--json', str(out)], env=env, capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0 or not out.exists():
        msg = f'{" ".join(cmd)} failed ({proc.returncode}): {proc.stderr[-2000:]}'
        raise RuntimeError(msg)
    data: dict[str, Any] = json.loads(out.read_text())
    return data


def bag_timing(bag: Path) -> dict[str, Any]:
    """Odometry gaps and late commands of a recorded run (recorder receive times)."""
    reader = open_reader(bag)
    try:
        store = make_typestore(reader.connections)
        odom_conn = [c for c in reader.connections if c.topic.endswith('odom')]
        cmd_conn = [c for c in reader.connections if c.topic.endswith('wheel_torques')]
        odom: list[tuple[int, int]] = []      # (stamp ns, receive ns)
        cmd: list[tuple[int, int]] = []       # (odometry stamp answered ns, receive ns)
        for conn, logtime, raw in reader.messages(connections=odom_conn + cmd_conn):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn in odom_conn:
                st = msg.header.stamp
                odom.append((st.sec * 1_000_000_000 + st.nanosec, logtime))
            else:
                for d in msg.layout.dim:
                    if d.label.startswith(STAMP_LABEL):
                        cmd.append((int(d.label[len(STAMP_LABEL):]), logtime))
    finally:
        reader.close()
    odom.sort()
    recv = np.array([r for _, r in odom], dtype=np.int64)
    stamps = np.array([s for s, _ in odom], dtype=np.int64)
    gaps = np.diff(np.sort(recv)) / 1e9 if len(recv) > 1 else np.zeros(0)
    late = 0
    for s, r in cmd:
        j = int(np.searchsorted(stamps, s, side='right'))   # the next odometry
        if j < len(stamps) and r > recv[j]:
            late += 1
    return {'odometry': len(odom), 'commands': len(cmd), 'late_commands': late,
            'gaps_over_15ms': int(np.sum(gaps > 0.015)),
            'gaps_over_50ms': int(np.sum(gaps > 0.05)),
            'largest_gap_ms': float(gaps.max() * 1e3) if len(gaps) else 0.0}


def _measure(args: argparse.Namespace, cli: list[str], env: dict[str, str], tmp: Path,
             cases: list[dict[str, Any]]) -> None:
    """Offline twins first, then the real-time runs, alternating the cases (fills ``cases``)."""
    for csv in args.waypoints:
        for cfg in args.config:
            sim = _metrics(cli + ['simulate', '--config', cfg, '--trajectory', 'waypoints',
                                  '--waypoints', csv, '--duration', str(args.duration)],
                           tmp / 'offline.json', env)
            cases.append({'config': cfg, 'waypoints': csv, 'offline': sim[KEY], 'runs': []})
    for i in range(args.runs + (1 if args.lockstep else 0)):
        lockstep = args.lockstep and i == args.runs
        for n, case in enumerate(cases):
            bag = tmp / f'bag-{n}-{i}'
            before = _load()
            cmd = cli + ['run', '--config', case['config'], '--waypoints', case['waypoints'],
                         '--duration', str(args.duration), '--domain-id', str(args.domain_id),
                         '--bag', str(bag), '--quiet'] + (['--lockstep'] if lockstep else [])
            if args.rt_priority and not lockstep:
                cmd += ['--rt-priority', str(args.rt_priority)]
            res = _metrics(cmd, tmp / 'run.json', env)
            row: dict[str, Any] = {
                'lockstep': lockstep,
                KEY: res[KEY], 'ratio_to_offline': res[KEY] / case['offline'],
                'load_before': round(before, 2), 'load_after': round(_load(), 2)}
            if not lockstep:
                row.update(bag_timing(bag))
            case['runs'].append(row)
            print(f"{case['config']} {Path(case['waypoints']).name} run {i}"
                  f"{' lockstep' if lockstep else ''}: {res[KEY] * 1e3:.4f} mm "
                  f"({row['ratio_to_offline']:.3f} x offline {case['offline'] * 1e3:.4f} mm), "
                  f"load {before:.2f}, late {row.get('late_commands', '-')}, "
                  f"gaps>15ms {row.get('gaps_over_15ms', '-')}", flush=True)


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table, write bench/results/realtime.json."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--config', nargs='+', default=DEFAULT_CONFIGS)
    ap.add_argument('--waypoints', nargs='+', default=DEFAULT_WAYPOINTS)
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--duration', type=float, default=17.0)
    ap.add_argument('--domain-id', type=int, default=141)
    ap.add_argument('--lockstep', action='store_true', help='also one --lockstep run per case')
    ap.add_argument('--rt-priority', type=int, default=0,
                    help='smc-tracker run --rt-priority N for the real-time runs (0: off)')
    ap.add_argument('--hogs', type=int, default=0,
                    help='busy-loop processes (nice 0) beside the real-time runs, like a '
                         'loaded machine')
    ap.add_argument('--out', default=None, help='results directory (default bench/results)')
    ap.add_argument('--name', default='realtime', help='result file name (default realtime)')
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(args.domain_id))
    cli = _cli()
    tmp = Path(tempfile.mkdtemp(prefix='realtime_check_'))
    cases: list[dict[str, Any]] = []
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(args.hogs)]
    try:
        _measure(args, cli, env, tmp, cases)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    rows = []
    for case in cases:
        rt = [r for r in case['runs'] if not r['lockstep']]
        ratios = [r['ratio_to_offline'] for r in rt]
        case['within_20_percent'] = sum(abs(x - 1.0) <= TOLERANCE for x in ratios)
        rows.append([Path(case['config']).parent.name, Path(case['waypoints']).name,
                     f"{case['offline'] * 1e3:.4f}",
                     ', '.join(f'{r[KEY] * 1e3:.4f}' for r in rt),
                     ', '.join(f'{x:.3f}' for x in ratios),
                     f"{case['within_20_percent']}/{len(rt)}",
                     ', '.join(str(r['late_commands']) for r in rt)])
    print(common.table(['gains', 'trajectory', 'offline [mm]', 'real time [mm]', 'ratio',
                        'within 20 %', 'late commands'], rows))
    data = {'metric': KEY, 'tolerance': TOLERANCE, 'duration_s': args.duration,
            'rt_priority': args.rt_priority, 'hogs': args.hogs, 'cases': cases}
    path = common.write_json(args.name, data, Path(args.out) if args.out else None)
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
