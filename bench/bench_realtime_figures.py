"""
Real-time figures of the nodes over DDS that the tests do not assert (they run on sim time).

Three measurements, each repeated ``--runs`` times, on localhost DDS in the
benchmarks' domain range (160-179):

- ``unicycle_rate``: the odometry rate [Hz] of the independent test robot
  (``test/support/independent_unicycle.py``, nominal 50 Hz, steady-clock timer) while a
  probe commands it at 50 Hz for 2 s, from the odometry stamps;
- ``watchdog``: the controller's reaction to odometry that stops (the sim robot
  frozen with SIGSTOP, ``odom_timeout`` 0.3 s): the time from the last odometry
  stamp before the pause to the first stale ``controller_state`` row, on the
  nodes' own clock (system time), against the timeout;
- ``circle``: the RMS position error [mm] over the second half of a 12 s,
  1 m/s circle of the package's reference_publisher + smc_controller driving the
  independent robot in real time (50 Hz odometry, cmd_vel), as
  ``test/support/independent_runs.py`` measures it;
- ``fleet_tracking``: two robots of one fleet process on the wall clock
  (``smc-tracker run --robots 2 --trajectories condition2,circle --duration 7``,
  as ``test/ros/test_fleet.py`` runs them for 5 s): each robot's largest position
  error [m] over the last 0.5 s and its final error (the run's metrics).

Run: ``python bench/bench_realtime_figures.py [--runs 5] [--only NAME ...]
[--name realtime_figures] [--domains 160-179]``; writes ``bench/results/NAME.json`` with the
machine (CPU, cores, load before and after) and every run's figures as data.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / 'test' / 'support'))
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402
import ros_common  # type: ignore[import-not-found]  # noqa: E402

SPAN = (ros_common.DOMAIN_FIRST, ros_common.DOMAIN_LAST)
ODOM_TIMEOUT = 0.3   # [s] the controller's odom_timeout in the watchdog runs


def unicycle_rate(domain: int) -> dict[str, Any]:
    """Odometry rate [Hz] of the independent robot while commanded at 50 Hz for 2 s."""
    from geometry_msgs.msg import Twist
    from independent_unicycle import UnicycleThread
    from nav_msgs.msg import Odometry
    from ros_helpers import TestGraph, wait_for
    with UnicycleThread(domain, stamped=False) as robot, TestGraph(domain) as g:
        odom = g.subscribe('odom', Odometry)
        pub = g.node.create_publisher(Twist, 'cmd_vel', 10)
        assert wait_for(lambda: pub.get_subscription_count() > 0, 20.0, g.spin_once)
        g.wait_for_messages('odom', 5, 10.0)
        odom.clear()
        cmd = Twist()
        cmd.linear.x, cmd.angular.z = 1.0, 0.5
        for _ in range(100):
            pub.publish(cmd)
            g.spin_for(0.02)
        stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in odom])
        commands = robot.robot.commands
    period = np.diff(stamps)
    return {'rate_hz': float((len(stamps) - 1) / (stamps[-1] - stamps[0])),
            'period_ms_p50_p99_max': [1e3 * ros_common.pct(period, 50),
                                      1e3 * ros_common.pct(period, 99),
                                      1e3 * float(period.max())],
            'commands_received_of_100': commands}


def watchdog(domain: int) -> dict[str, Any]:
    """Delay [s] from the last odometry before a pause to the first stale controller_state."""
    from nav_msgs.msg import Odometry
    from ros_helpers import CONFIG, start_node, stop_all, TestGraph, wait_for, \
        wait_for_controller
    from smc_tracker.wire import decode
    from std_msgs.msg import Float64MultiArray
    procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                        extra_params={'odom_timeout': ODOM_TIMEOUT}),
             start_node('smc_tracker.ros.reference_node', CONFIG, domain)]
    try:
        with TestGraph(domain) as g:
            states = g.subscribe('controller_state', Float64MultiArray)
            odom = g.subscribe('odom', Odometry)
            assert wait_for_controller(g, 30.0)
            robot = start_node('smc_tracker.ros.robot_node', CONFIG, domain)
            procs.append(robot)
            assert wait_for(lambda: len(odom) >= 100, 40.0, g.spin_once)
            robot.send_signal(signal.SIGSTOP)
            t_stop = time.time()           # [s] system time, the nodes' clock
            g.spin_for(1.0)
            n_paused = len(odom)
            robot.send_signal(signal.SIGCONT)
            t_cont = time.time()
            g.spin_for(0.5)
    finally:
        stop_all(procs)
    stamps = sorted(decode.time_to_ns(o.header.stamp) * 1e-9 for o in odom[:n_paused])
    last = max(t for t in stamps if t <= t_stop + 0.05)
    rows = [decode.controller_state_from_msg(m) for m in states]
    stale = [r for r in rows if last < r['t'] < t_cont and r['status'] != 0]
    delay = stale[0]['t'] - last if stale else math.nan
    return {'odom_timeout_s': ODOM_TIMEOUT, 'stop_after_last_odometry_s': delay,
            'late_beyond_timeout_plus_period_ms': 1e3 * (delay - ODOM_TIMEOUT - 0.01)}


def circle(domain: int) -> dict[str, Any]:
    """Measure the RMS position error [mm] over 6-12 s of a real-time 1 m/s circle."""
    from independent_runs import circle_rms, run_graph
    duration = 12.0
    res = run_graph(domain, {'circle.speed': 1.0, 'circle.duration': duration}, {},
                    duration + 1.0, from_active=True)
    period = np.diff(res.odom_t)
    return {'rms_second_half_mm': 1e3 * circle_rms(res, duration),
            'odometry_period_ms_p50_max': [1e3 * ros_common.pct(period, 50),
                                           1e3 * float(period.max())]}


def fleet_tracking(domain: int) -> dict[str, Any]:
    """Measure the two robots' errors [m] at the end of a 7 s fleet run on the wall clock."""
    import json
    import os
    import subprocess
    import tempfile
    from ros_helpers import ros_env
    from smc_tracker.analysis.align import aligned_series
    from smc_tracker.launcher.bag import read_bag_run
    duration = 7.0
    with tempfile.TemporaryDirectory() as tmp:
        bag, metrics = Path(tmp) / 'bag', Path(tmp) / 'm.json'
        env = ros_env(domain)
        env['PYTHONPATH'] = str(HERE.parent) + os.pathsep + env['PYTHONPATH']
        subprocess.run([sys.executable, '-m', 'smc_tracker.cli', 'run', '--robots', '2',
                        '--trajectories', 'condition2,circle', '--domain-id', str(domain),
                        '--duration', str(duration), '--quiet', '--bag', str(bag),
                        '--json', str(metrics)], env=env, cwd=tmp, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, timeout=240)
        m = json.loads(metrics.read_text())
        out: dict[str, Any] = {}
        for ns in ('robot1', 'robot2'):
            s = aligned_series(read_bag_run(bag, ns, duration))
            late = s['t'] >= duration - 0.5
            out[f'{ns}_max_error_last_0_5_s_m'] = float(np.hypot(s['xe'], s['ye'])[late].max())
            out[f'{ns}_final_position_error_m'] = float(m[ns]['final_position_error_m'])
    return out


FIGURES: dict[str, Callable[[int], dict[str, Any]]] = {
    'unicycle_rate': unicycle_rate, 'watchdog': watchdog, 'circle': circle,
    'fleet_tracking': fleet_tracking}


def main(argv: list[str] | None = None) -> int:
    """Measure the figures and write the results JSON."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--only', action='append', choices=sorted(FIGURES), default=None)
    ap.add_argument('--name', default='realtime_figures')
    ap.add_argument('--out', type=Path, default=None, help='results directory')
    ap.add_argument('--domains', default=f'{SPAN[0]}-{SPAN[1]}',
                    help='ROS_DOMAIN_ID range first-last to claim ids from')
    a = ap.parse_args(argv)
    if a.runs < 1:
        ap.error(f'--runs must be at least 1, got {a.runs}')
    try:
        span = tuple(int(v) for v in a.domains.split('-'))
        assert len(span) == 2 and 0 <= span[0] <= span[1] <= 232
    except (ValueError, AssertionError):
        ap.error(f'--domains must be first-last within 0-232, got {a.domains!r}')
    from ros_helpers import claim_domain
    names = a.only or list(FIGURES)
    load_before = ros_common.load_average()
    results: dict[str, Any] = {}
    for name in names:
        runs = []
        for _ in range(a.runs):
            with claim_domain(span=span) as d:  # type: ignore[arg-type]
                row = FIGURES[name](d)
            row['load_average_1_5_15'] = ros_common.load_average()
            print(name, row, flush=True)
            runs.append(row)
        results[name] = runs
    path = common.write_json(a.name, {
        'goal': 'real-time figures of the nodes (rates, watchdog delay, tracking in real '
                'time) measured here, not asserted by the tests',
        'settings': {'runs': a.runs, 'figures': names, 'odom_timeout_s': ODOM_TIMEOUT},
        'load_average_before': load_before, 'load_average_after': ros_common.load_average(),
        'results': results}, a.out)
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
