"""
Many robots at 100 Hz: one ``fleet`` process against a process per node, side by side.

For each N: N namespaced robots (``/r0`` ... ``/r<N-1>``: ``reference_publisher``,
``smc_controller``, ``sim_robot`` on a circle) either hosted by ONE ``fleet``
process on one ``EventsExecutor`` (``smc_tracker.ros.fleet``), or as 3 N
processes (``bench_scale.run_scale``). A raw probe records every robot's
``odom`` and ``wheel_torques`` with the middleware receive times; per robot:
the command rate held and the missed control periods (``ros_common.loop_stats``:
1 - commands received / periods in the window), the goal being < 1 % for
every robot. The CPU time of the node processes over the window is reported, and for
the fleet that of its main thread (the executor's), also per robot step.

Domains: ``SMC_TEST_DOMAINS`` (first-last) if set, else ``ros_common``'s range.
Run: ``python bench/bench_fleet.py [--fleet 16 32] [--separate 16] [--seconds 3]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402
import ros_common as rc  # type: ignore[import-not-found]  # noqa: E402

RATE_HZ = 100.0
MISSED_LIMIT = 0.01
SETTLE_S = 3.0   # [s] after every robot commanded 20 times, before the measured window
TRAJECTORY_RESOLUTION_S = 0.5   # [s] between the points of the trajectory message


def _domain() -> int:
    """Return the first domain of ``SMC_TEST_DOMAINS`` (and allow that range in ros_common)."""
    text = os.environ.get('SMC_TEST_DOMAINS', '')
    if not text:
        return rc.DOMAIN_FIRST + 4
    try:
        first, last = (int(v) for v in text.split('-'))
    except ValueError:
        msg = f'SMC_TEST_DOMAINS must be first-last, e.g. 200-219, got {text!r}'
        raise ValueError(msg) from None
    rc.DOMAIN_FIRST, rc.DOMAIN_LAST = first, last
    return last - 1


def fleet_params(out: Path, dt: float) -> Path:
    """Write the namespaced config with ``dt`` for every node and a long circle."""
    import yaml
    rc.namespaced_config(out)
    data = yaml.safe_load(out.read_text())
    for key, block in data.items():
        prm = block.setdefault('ros__parameters', {})
        if key.endswith(('smc_controller', 'sim_robot', 'reference_publisher')):
            prm['dt'] = dt
        if key.endswith('reference_publisher'):
            # 200 s of circle (the last robot of 32 starts minutes after the first), as a
            # trajectory of 401 points (every 0.5 s) rather than 4001: each controller
            # converts, checks and republishes (active_trajectory) the whole trajectory at
            # its start, 10x the CPU at 0.05 s, which kept the last separate-process robots
            # from starting at all on 2 cores
            prm.update(duration=200.0, trajectory='circle',
                       trajectory_resolution=TRAJECTORY_RESOLUTION_S)
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def run_fleet(n: int, seconds: float, work: Path, domain: int,
              rate_hz: float = RATE_HZ) -> dict[str, Any]:
    """Run ``n`` robots in one fleet process at ``rate_hz``; per-robot loop statistics."""
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    dt = 1.0 / rate_hz
    work.mkdir(parents=True, exist_ok=True)
    params = fleet_params(work / 'params.yaml', dt)
    load_before = rc.load_average()
    t_start = time.monotonic()
    names = [f'r{k}' for k in range(n)]
    with rc.Probe(domain) as probe, rc.NodeProcs(domain, work / 'logs', params) as procs:
        boxes = {ns: (probe.watch(f'/{ns}/odom', Odometry, rc.odom_stamp_ns),
                      probe.watch(f'/{ns}/wheel_torques', Float64MultiArray,
                                  rc.torque_stamp_ns)) for ns in names}
        procs.start('fleet', 'smc_tracker.ros.fleet', None,
                    args=['--namespaces', ','.join(names)])
        main: list[float | None] = []
        startup_s, window, cpu0, cpu1, codes, note = _measure(
            probe, procs, boxes, 120.0 + 5.0 * n, seconds, t_start,
            lambda waiting: (f'fleet of {n}: no commands from {waiting}; dead {procs.dead()}:\n'
                             f'{procs.log_tail("fleet")}'),
            lambda: main.append(procs.main_thread_seconds('fleet')))
    wall = (window[1] - window[0]) / 1e9
    row = _result('fleet (1 process)', n, 1, boxes, dt, window, seconds, startup_s,
                  (cpu1.get('fleet', 0.0) - cpu0.get('fleet', 0.0)) / wall, codes,
                  load_before, rate_hz, note)
    # the executor's one thread: its CPU over the window, and per robot step (one command)
    if len(main) == 2 and None not in main:
        used = float(main[1]) - float(main[0])   # type: ignore[arg-type]
        steps = row['mean_command_rate_hz'] * n * wall
        row['main_thread_cores'] = used / wall
        row['main_thread_ms_per_robot_step'] = 1e3 * used / steps if steps > 0 else None
    return row


def run_separate(n: int, seconds: float, work: Path, domain: int,
                 rate_hz: float = RATE_HZ) -> dict[str, Any]:
    """
    Run ``n`` robots as 3 n processes (as ``bench_scale``, the same trajectory as the fleet).

    The robots start one after the other: robot k's three processes are started once
    robot k-1 commanded (or after ``STAGGER_S``; within the start-up's time limit
    ``START_TIMEOUT_S + START_PER_ROBOT_S n``), so that 3 n Python processes do not
    import rclpy and join the DDS graph all at once on 2 cores (16 robots started at
    once, under load, never commanded). A robot that still does not command is reported
    with what the probe saw of it, its processes' state and the end of its logs.
    """
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    dt = 1.0 / rate_hz
    work.mkdir(parents=True, exist_ok=True)
    params = fleet_params(work / 'params.yaml', dt)
    load_before = rc.load_average()
    t_start = time.monotonic()
    names = [f'r{k}' for k in range(n)]
    with rc.Probe(domain) as probe, rc.NodeProcs(domain, work / 'logs', params) as procs:
        boxes = {ns: (probe.watch(f'/{ns}/odom', Odometry, rc.odom_stamp_ns),
                      probe.watch(f'/{ns}/wheel_torques', Float64MultiArray,
                                  rc.torque_stamp_ns)) for ns in names}
        late: list[str] = []
        deadline = t_start + START_TIMEOUT_S + START_PER_ROBOT_S * n   # the whole start-up
        for ns in names:
            for node, module in SEPARATE_NODES:
                procs.start(f'{ns}_{node}', module, None, ns=ns)
            wait = min(STAGGER_S, max(0.0, deadline - time.monotonic()))
            if not probe.spin_until(lambda ns=ns: len(boxes[ns][1]) > 0
                                    or any(d.startswith(f'{ns}_') for d in procs.dead()),
                                    wait):
                late.append(ns)
        startup_s, window, cpu0, cpu1, codes, note = _measure(
            probe, procs, boxes, max(30.0, deadline - time.monotonic()), seconds, t_start,
            lambda waiting: _separate_failure(n, waiting, late, boxes, procs, t_start))
    wall = (window[1] - window[0]) / 1e9
    return _result('separate processes', n, 3 * n, boxes, dt, window, seconds, startup_s,
                   sum(cpu1[p] - cpu0.get(p, cpu1[p]) for p in cpu1) / wall, codes,
                   load_before, rate_hz, note)


SEPARATE_NODES = (('smc_controller', 'smc_tracker.ros.controller_node'),
                  ('reference_publisher', 'smc_tracker.ros.reference_node'),
                  ('sim_robot', 'smc_tracker.ros.robot_node'))
STAGGER_S = 20.0            # [s] longest wait for a robot's first command before the next
START_TIMEOUT_S = 60.0      # [s] the whole start-up (every robot 20 commands) within this
START_PER_ROBOT_S = 10.0    # [s] ... plus this per robot (at least 30 s after the last start)


def _separate_failure(n: int, waiting: list[str], late: list[str], boxes: dict[str, Any],
                      procs: Any, t_start: float) -> str:
    """Say why the separate-process robots did not all start (one line first, then details)."""
    dead = procs.dead()
    seen = {ns: (len(boxes[ns][0]), len(boxes[ns][1])) for ns in waiting}
    no_odom = [ns for ns in waiting if seen[ns][0] == 0]
    reason = ('processes died: ' + ', '.join(dead) if dead
              else f'{len(no_odom)} of them published no odometry' if no_odom
              else 'their odometry came but no (or too few) commands')
    lines = [f'{n} robots did not all start within {time.monotonic() - t_start:.0f} s: '
             f'{len(waiting)} short of 20 commands ({", ".join(waiting)}); {reason}; '
             f'load {rc.load_average()}',
             f'  robots without a command {STAGGER_S:.0f} s after their start: '
             f'{", ".join(late) or "none"}',
             '  seen by the probe (odometry, commands): '
             + ', '.join(f'{ns} {o}/{c}' for ns, (o, c) in seen.items())]
    for name in (dead or [f'{waiting[0]}_{node}' for node, _ in SEPARATE_NODES])[:3]:
        lines.append(f'  log of {name}:\n' + procs.log_tail(name, 8))
    return '\n'.join(lines)


def _measure(probe: Any, procs: Any, boxes: dict[str, Any], timeout: float, seconds: float,
             t_start: float, failure: Any, at_edges: Any = None
             ) -> tuple[float, tuple[int, int], dict[str, float], dict[str, float],
                        dict[str, int], str | None]:
    """
    Wait until every robot commanded, settle ``SETTLE_S``, measure ``seconds``; stop.

    Return (start-up [s], measured window [ns], CPU seconds before and after, exit codes,
    the start-up failure or None). ``failure(waiting)`` is the message when a robot never
    commands or a process dies: a dead process ends the run (RuntimeError); robots that did
    not start in time are measured as they are (no commands: 100 % missed), the others too,
    and the message is kept (printed, and in the row as ``start_failure``).
    ``at_edges()``, if given, is called right before and right after the window.
    """
    ok = probe.spin_until(lambda: all(len(c) >= 20 for _o, c in boxes.values())
                          or bool(procs.dead()), timeout)
    waiting = [ns for ns, (_o, c) in boxes.items() if len(c) < 20]
    if procs.dead() or len(waiting) == len(boxes):
        raise RuntimeError(failure(waiting))
    note = None if ok else failure(waiting)
    if note is not None:
        print(note, flush=True)
    startup_s = time.monotonic() - t_start
    probe.spin_for(SETTLE_S)
    if at_edges is not None:
        at_edges()
    (t0, t1), cpu0, cpu1 = procs.measure_window(probe, seconds)
    if at_edges is not None:
        at_edges()
    codes = procs.stop()
    probe.drain(0.3)
    return startup_s, (t0, t1), cpu0, cpu1, codes, note


def _result(mode: str, n: int, processes: int, boxes: dict[str, Any], dt: float,
            window: tuple[int, int], seconds: float, startup_s: float, cpu: float,
            codes: dict[str, int], load_before: list[float], rate_hz: float,
            note: str | None = None) -> dict[str, Any]:
    per_robot = []
    for ns, (odom, cmds) in boxes.items():
        st = rc.loop_stats(odom, cmds, dt, window)
        per_robot.append({'robot': ns, **st, 'held': st['missed_fraction'] < MISSED_LIMIT})
    missed = [r['missed_fraction'] for r in per_robot]
    return {'mode': mode, 'robots': n, 'processes': processes, 'rate_hz': rate_hz,
            'seconds': seconds, 'startup_s': startup_s, 'per_robot': per_robot,
            'robots_held': sum(r['held'] for r in per_robot),
            'worst_missed_fraction': max(missed),
            'median_missed_fraction': float(np.median(missed)),
            'mean_command_rate_hz': float(np.mean([r['command_rate_hz'] for r in per_robot])),
            'min_command_rate_hz': float(min(r['command_rate_hz'] for r in per_robot)),
            'latency_p99_ms_median_over_robots': float(np.median(
                [r['latency_ms']['p99'] for r in per_robot])),
            'cpu_cores_used': cpu,
            'exit_codes_nonzero': {k: v for k, v in codes.items() if v not in (0, -2)},
            'load_before': load_before, 'load_after': rc.load_average(),
            'started': sum(1 for _o, c in boxes.values() if len(c) >= 20),
            'start_failure': note}


HEADERS = ['mode', 'robots', 'processes', 'robots held (<1 % missed)', 'mean cmd/s',
           'min cmd/s', 'worst missed %', 'median missed %', 'lat p99 ms (median robot)',
           'CPU cores', 'main thread cores / ms per robot step', 'start-up s',
           'load before/after']


def _main(r: dict[str, Any]) -> str:
    """Format the fleet's main-thread column: cores / ms per robot step ('-': not measured)."""
    cores, ms = r.get('main_thread_cores'), r.get('main_thread_ms_per_robot_step')
    if cores is None or ms is None:
        return '-'
    return f'{cores:.2f} / {ms:.3f}'


def _row(r: dict[str, Any]) -> list[Any]:
    if 'error' in r:
        return [r['mode'], r['robots'], r['processes'], f'failed: {r["error"][:80]}',
                *[''] * (len(HEADERS) - 4)]
    held = f'{r["robots_held"]}/{r["robots"]}'
    if r.get('start_failure'):
        held += f' ({r["started"]} started)'
    return [r['mode'], r['robots'], r['processes'], held,
            r['mean_command_rate_hz'], r['min_command_rate_hz'],
            100 * r['worst_missed_fraction'], 100 * r['median_missed_fraction'],
            r['latency_p99_ms_median_over_robots'], r['cpu_cores_used'], _main(r),
            r['startup_s'],
            f'{r["load_before"][0] if r["load_before"] else ""}/'
            f'{r["load_after"][0] if r["load_after"] else ""}']


def run(fleet: tuple[int, ...], separate: tuple[int, ...], seconds: float,
        out_dir: Path | None = None) -> dict[str, Any]:
    """Run the fleet sizes, then the separate-process sizes; write ``fleet.json``."""
    domain = _domain()
    work = Path(tempfile.mkdtemp(prefix='bench_fleet_'))
    rows = []
    for mode, sizes in (('fleet', fleet), ('separate', separate)):
        for n in sizes:
            try:
                if mode == 'fleet':
                    rows.append(run_fleet(n, seconds, work / f'fleet{n}', domain))
                else:
                    rows.append(run_separate(n, seconds, work / f'sep{n}', domain))
            except RuntimeError as exc:   # did not start: reported, the next size runs
                rows.append({'mode': 'fleet (1 process)' if mode == 'fleet'
                             else 'separate processes', 'robots': n,
                             'processes': 1 if mode == 'fleet' else 3 * n,
                             'error': str(exc).splitlines()[0], 'error_detail': str(exc),
                             'load': rc.load_average()})
                print(str(exc), flush=True)
            print(common.table(HEADERS, [_row(rows[-1])]), flush=True)
    goal = {f'{r["mode"]} {r["robots"]}': r.get('robots_held') == r['robots'] for r in rows}
    data = {'goal': {'missed_limit': MISSED_LIMIT, 'rate_hz': RATE_HZ, 'held': goal},
            'settings': {'fleet': list(fleet), 'separate': list(separate),
                         'seconds_per_run': seconds, 'settle_s': SETTLE_S, 'domain_id': domain,
                         'trajectory': 'circle', 'trajectory_duration_s': 200.0,
                         'trajectory_resolution_s': TRAJECTORY_RESOLUTION_S},
            'rows': rows}
    path = common.write_json('fleet', data, out_dir)
    print('\n## 100 Hz robots: one fleet process vs separate processes')
    print(common.table(HEADERS, [_row(r) for r in rows]))
    print(f'wrote {path}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--fleet N...``, ``--separate N...``, ``--seconds``, ``--out-dir``."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--fleet', type=int, nargs='*', default=[16, 32], help='fleet sizes')
    ap.add_argument('--separate', type=int, nargs='*', default=[16],
                    help='robot counts as separate processes')
    ap.add_argument('--seconds', type=float, default=3.0, help='measured seconds per run')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    a = ap.parse_args(argv)
    run(tuple(a.fleet), tuple(a.separate), a.seconds, a.out_dir)
    return 0


if __name__ == '__main__':
    sys.exit(main())
