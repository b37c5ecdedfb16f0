"""
The ROS control loop over DDS: highest control rate held, odometry-to-command latency.

``sim_robot``, ``smc_controller`` and ``reference_publisher`` run as separate
processes on localhost (a private domain of 160-179), with ``dt`` = 1 / rate
in the three of them. A raw probe in this process records the middleware
receive time of every ``odom`` and ``wheel_torques`` message, and the
odometry stamp each command answers (``layout.dim[1].label``). A rate is
*held* when fewer than 1 % of the control periods of the window have no
command. The latency is the command's arrival minus the header stamp of the
odometry it answers.

The sweep runs the nodes as configured (the controller's ``trigger: odom``,
a control step on each odometry arrival; all nodes on the EventsExecutor).
Then, at 100 Hz and at the goal rate, the same loop with ``trigger: timer``
(a control step on every tick of a ``dt`` timer: the baseline, measured in
the same run), and a cProfile of the controller and the robot.

Run: ``python bench/bench_ros_loop.py [--quick | --smoke] [--out-dir DIR]``
(``--smoke``: one graph, the profiled 100 Hz run, a 0.2 s warm-up, a 60 s
circle: the script runs and writes its file).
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

DOMAIN = 161
RATES = (100, 200, 500, 1000)
MISSED_LIMIT = 0.01            # fewer than 1 % of the periods missed
GOAL_RATE_HZ = 500
GOAL_P99_MS = 2.0
CONTROLLER = 'smc_tracker.ros.controller_node'
VARIANTS = {   # name -> extra parameters of the controller
    'node, trigger odom': {'trigger': 'odom'},
    'node, trigger timer': {'trigger': 'timer'},
}
BASELINE = 'node, trigger odom'   # the configured default
REFERENCE_S = 1000.0   # [s] of the reference's circle: it outlasts every run
COMPARE = 'node, trigger timer'


def run_loop(rate_hz: float, seconds: float, log_dir: Path, variant: str = BASELINE,
             warmup: float = 1.0, profile: bool = False, domain: int | None = None,
             reference_s: float = REFERENCE_S) -> dict[str, Any]:
    """
    Run the three nodes at ``rate_hz`` and measure ``seconds`` of the loop.

    ``reference_s``: the circle's duration (longer than the run).
    """
    domain = DOMAIN if domain is None else domain
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    dt = 1.0 / rate_hz
    extra = VARIANTS[variant]
    load_before = rc.load_average()
    prof = {n: (log_dir / f'{n}.prof' if profile else None)
            for n in ('smc_controller', 'sim_robot')}
    with rc.Probe(domain) as probe, rc.NodeProcs(domain, log_dir) as procs:
        odom = probe.watch('/odom', Odometry, rc.odom_stamp_ns)
        cmds = probe.watch('/wheel_torques', Float64MultiArray, rc.torque_stamp_ns)
        procs.start('smc_controller', CONTROLLER, {'dt': dt, **extra},
                    profile_to=prof['smc_controller'])
        procs.start('reference_publisher', 'smc_tracker.ros.reference_node',
                    {'dt': dt, 'duration': reference_s, 'trajectory': 'circle'})
        procs.start('sim_robot', 'smc_tracker.ros.robot_node', {'dt': dt},
                    profile_to=prof['sim_robot'])
        started = probe.spin_until(lambda: len(cmds) >= 20 or bool(procs.dead()), 60.0)
        if not started or procs.dead():
            tails = {n: procs.log_tail(n) for n, _ in procs.procs}
            msg = f'loop at {rate_hz} Hz did not start: dead {procs.dead()}; logs {tails}'
            raise RuntimeError(msg)
        probe.spin_for(warmup)
        (t0, t1), cpu0, cpu1 = procs.measure_window(probe, seconds)
        codes = procs.stop(names=['sim_robot'])
        codes.update(procs.stop())
        probe.drain(0.3)
    stats = rc.loop_stats(odom, cmds, dt, (t0, t1))
    periods = stats['periods']
    cpu = {n: (cpu1[n] - cpu0[n]) for n in cpu1 if n in cpu0}
    stats['cpu_us_per_period'] = {n: 1e6 * c / periods for n, c in cpu.items()}
    stats['cpu_cores_used'] = sum(cpu.values()) / ((t1 - t0) / 1e9)
    out = {'rate_hz': rate_hz, 'dt_s': dt, 'variant': variant, 'seconds': seconds,
           'held': stats['missed_fraction'] < MISSED_LIMIT, **stats,
           'exit_codes': codes, 'load_before': load_before, 'load_after': rc.load_average()}
    if profile:
        out['profile'] = {n: _profile_top(p) for n, p in prof.items() if p is not None}
    return out


def _cpu_us(fn: Any, n: int) -> float:
    """CPU time (process, all threads) per call of ``fn`` [us], best of 3 blocks of ``n``."""
    best = float('inf')
    for _ in range(3):
        t0 = time.process_time_ns()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time_ns() - t0) / n / 1000.0)
    return best


def hot_path_costs(n: int = 2000, domain: int | None = None) -> list[dict[str, Any]]:
    """
    CPU cost per call of the pieces of one control period, in this process.

    Process CPU time, not wall time, so the load of the machine inflates it
    much less. Publishing goes to a subscriber in a second context (another
    DDS participant), never spun, keep-last 10.
    """
    import os
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    from smc_tracker.params import load_config
    from smc_tracker.core.controllers import control, initial_memory
    from smc_tracker.core.ops import SCALAR
    from smc_tracker.core.references import Reference
    from smc_tracker.wire import decode, encode
    domain = DOMAIN if domain is None else domain
    prm = load_config(rc.CONFIG).controller
    ref = Reference(1.0, 2.0, 1.0, 0.5, 1.0, 0.5, 0.0, 0.0)
    state = (1.8, 0.9, 0.45, 0.9, 0.4)
    mem = initial_memory(ref, prm)
    cmd = control(state, ref, mem, prm, SCALAR)
    stamp = 1_700_000_000_000_000_000
    odom = encode.state_to_odom(state, stamp)
    torq = encode.torques_to_msg(cmd.tau_r, cmd.tau_l, ('right', 'left'), stamp)
    odom_raw = bytes(serialize_message(odom))
    rows = [
        ('core control() step (float backend)', lambda: control(state, ref, mem, prm, SCALAR)),
        ('odom_to_state (controller input)', lambda: decode.odom_to_state(odom)),
        ('state_to_odom (robot output)', lambda: encode.state_to_odom(state, stamp)),
        ('torques_to_msg + controller_state_msg (controller output)',
         lambda: (encode.torques_to_msg(cmd.tau_r, cmd.tau_l, ('right', 'left'), stamp),
                  encode.controller_state_msg(1.0, cmd, 0))),
        ('serialize_message(Odometry)', lambda: serialize_message(odom)),
    ]
    out = [{'what': w, 'cpu_us': _cpu_us(f, n)} for w, f in rows]
    ctx, ctx2 = Context(), Context()
    rclpy.init(context=ctx, domain_id=domain)
    rclpy.init(context=ctx2, domain_id=domain)
    try:
        node = rclpy.create_node('bench_hot_path', context=ctx, enable_rosout=False,
                                 start_parameter_services=False)
        sink = rclpy.create_node('bench_hot_sink', context=ctx2, enable_rosout=False,
                                 start_parameter_services=False)
        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        po = node.create_publisher(Odometry, 'hot_odom', rel)
        pt = node.create_publisher(Float64MultiArray, 'hot_torques', rel)
        sink.create_subscription(Odometry, 'hot_odom', lambda m: None, rel)
        sink.create_subscription(Float64MultiArray, 'hot_torques', lambda m: None, rel)
        end = time.monotonic() + 10.0
        while (po.get_subscription_count() < 1 or pt.get_subscription_count() < 1) \
                and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.3)
        out += [{'what': 'publish(Odometry message), 1 subscriber',
                 'cpu_us': _cpu_us(lambda: po.publish(odom), n)},
                {'what': 'publish(Odometry pre-serialized bytes), 1 subscriber',
                 'cpu_us': _cpu_us(lambda: po.publish(odom_raw), n)},
                {'what': 'publish(wheel_torques message), 1 subscriber',
                 'cpu_us': _cpu_us(lambda: pt.publish(torq), n)}]
        for name, ex_cls in (('SingleThreadedExecutor', SingleThreadedExecutor),
                             ('EventsExecutor', EventsExecutor)):
            ex = ex_cls(context=ctx)
            ex.add_node(node)
            fired = [0]
            tmr = node.create_timer(1e-6, lambda: fired.__setitem__(0, fired[0] + 1))
            for _ in range(50):
                ex.spin_once(timeout_sec=0.01)
            fired[0] = 0
            t0 = time.process_time_ns()
            for _ in range(n):
                ex.spin_once(timeout_sec=0.01)
            cpu = time.process_time_ns() - t0
            node.destroy_timer(tmr)
            ex.remove_node(node)
            ex.shutdown()
            out.append({'what': f'{name}: spin_once dispatch of an empty timer callback',
                        'cpu_us': cpu / max(1, fired[0]) / 1000.0})
        sink.destroy_node()
        node.destroy_node()
    finally:
        ctx.try_shutdown()
        ctx2.try_shutdown()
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
            r['cpu_us_per_period'].get('smc_controller', float('nan')),
            r['cpu_us_per_period'].get('sim_robot', float('nan')), r['cpu_cores_used'],
            'yes' if r['held'] else 'no', f'{r["load_before"][0]}/{r["load_after"][0]}']


HEADERS = ['controller', 'rate Hz', 'cmd/s', 'odom/s', 'missed %', 'gaps>1.5dt %',
           'odom unanswered %', 'lat p50 ms', 'lat p99 ms', 'lat max ms',
           'odom transport p50 ms', 'odom arrival->cmd p50 ms', 'ctrl CPU us/period',
           'robot CPU us/period', 'graph CPU cores', 'held', 'load 1 min before/after']


SMOKE_WARMUP_S = 0.2        # [s] of the --smoke run's warm-up
SMOKE_REFERENCE_S = 60.0    # [s] of its circle: its trajectory message a sixteenth as long


def run(quick: bool = False, out_dir: Path | None = None, seconds: float | None = None,
        rates: tuple[float, ...] | None = None, smoke: bool = False) -> dict[str, Any]:
    """
    Sweep the rates, then ``trigger: timer`` at 100 Hz and at the goal rate, a profile.

    ``smoke``: the quick run in one graph (the sweep's run is the profiled one).
    """
    quick = quick or smoke
    secs = seconds if seconds is not None else (1.5 if quick else 3.0)
    rates = rates if rates is not None else ((100.0,) if quick else RATES)
    if smoke and rates != (100.0,):
        msg = f'--smoke runs at 100 Hz alone, got rates {list(rates)}'
        raise ValueError(msg)
    tmp = Path(tempfile.mkdtemp(prefix='bench_ros_loop_'))
    sweep = []
    for rate in rates:
        r = run_loop(rate, secs, tmp / f'sweep_{int(rate)}', profile=smoke,
                     warmup=SMOKE_WARMUP_S if smoke else 1.0,
                     reference_s=SMOKE_REFERENCE_S if smoke else REFERENCE_S)
        sweep.append(r)
        print(common.table(HEADERS, [_row(r)]), flush=True)
    held = [r['rate_hz'] for r in sweep if r['held']]
    max_held = max(held) if held else None
    # the timer-triggered controller (the baseline) at 100 Hz and at the goal rate
    compare_rows = []
    for rate in ([] if quick else (100.0, float(GOAL_RATE_HZ))):
        r = run_loop(rate, secs, tmp / f'timer_{int(rate)}', COMPARE)
        compare_rows.append(r)
        print(common.table(HEADERS, [_row(r)]), flush=True)
    hot = hot_path_costs(300 if quick else 3000)
    print(common.table(['piece of a control period', 'CPU us per call'],
                       [[h['what'], h['cpu_us']] for h in hot]), flush=True)
    prof_rate = 100.0 if quick else float(max_held or 100.0)
    prof = sweep[0] if smoke else run_loop(prof_rate, secs, tmp / 'profile', BASELINE,
                                           profile=True)
    at_max = next((r for r in sweep if r['rate_hz'] == max_held), None)
    p99_max = at_max['latency_ms']['p99'] if at_max else float('nan')
    timer_held = [r['rate_hz'] for r in compare_rows if r['held']]
    goal = {'rate_hz': GOAL_RATE_HZ, 'p99_ms': GOAL_P99_MS,
            'max_rate_held_hz': max_held,
            'p99_ms_at_100hz': next((r['latency_ms']['p99'] for r in sweep
                                     if r['rate_hz'] == 100.0), float('nan')),
            'p99_ms_at_max': p99_max,
            'rate_met': bool(max_held is not None and max_held >= GOAL_RATE_HZ),
            'latency_met': bool(max_held is not None and max_held >= GOAL_RATE_HZ
                                and p99_max < GOAL_P99_MS),
            'timer_max_rate_held_hz': max(timer_held) if timer_held else None}
    goal['met'] = goal['rate_met'] and goal['latency_met']
    data = {'goal': goal,
            'settings': {'rates_hz': list(rates), 'seconds_per_run': secs,
                         'warmup_s': SMOKE_WARMUP_S if smoke else 1.0,
                         'missed_limit': MISSED_LIMIT, 'domain_id': DOMAIN, 'quick': quick,
                         'trajectory': 'circle', 'controller': 'smc/proposed (config)',
                         'latency': 'command middleware receive time - answered odom stamp'},
            'hot_path_cpu_us': hot, 'sweep': sweep, 'timer_trigger': compare_rows,
            'profile': {'rate_hz': prof_rate, 'run': {k: v for k, v in prof.items()
                                                      if k != 'profile'},
                        'top': prof.get('profile', {})}}
    if smoke:
        data['settings'].update(smoke=True, reference_s=SMOKE_REFERENCE_S)
    path = common.write_json('ros_loop', data, out_dir)
    print('\n## ROS control loop (all runs)')
    print(common.table(HEADERS, [_row(r) for r in sweep + compare_rows]))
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
    """Command line: ``--quick``, ``--smoke``, ``--out-dir``, ``--seconds``, ``--rates``."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='one short run at 100 Hz')
    ap.add_argument('--smoke', action='store_true',
                    help='the quick run in one graph, profiled, short warm-up')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--seconds', type=float, default=None, help='measured seconds per run')
    ap.add_argument('--rates', type=float, nargs='*', default=None, help='rates to sweep [Hz]')
    a = ap.parse_args(argv)
    run(a.quick, a.out_dir, a.seconds, tuple(a.rates) if a.rates else None, a.smoke)
    return 0


if __name__ == '__main__':
    sys.exit(main())
