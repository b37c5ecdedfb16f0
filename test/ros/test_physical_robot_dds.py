"""
physical_robot + smc_controller + reference_publisher over DDS, lockstep (a claimed domain).

Two runs give the same odometry and ground truth, bit for bit, one message
per stamp k dt, and they equal the in-process chain of the same loops
(smc_tracker.physical.drive): the run is deterministic on simulated time.
"""

from __future__ import annotations

import math
import time

from nav_msgs.msg import Odometry
import pytest
from ros_helpers import (claim_domain, CONFIG, start_node, stop_node, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.core.references import Circle
from smc_tracker.params import defaults, load_config
from smc_tracker.wire import decode
from std_msgs.msg import Float64MultiArray

pytest.importorskip('mujoco')

pytestmark = pytest.mark.ros  # every test here talks over rclpy/DDS

DURATION = 1.0      # [s]: 100 lockstep steps
ON_CIRCLE = {'initial.x': 2.0, 'initial.y': 0.0, 'initial.theta': math.pi / 2}


def _first_per_stamp(msgs: list) -> list:
    seen: set[int] = set()
    out = []
    for m in msgs:
        ns = decode.time_to_ns(m.header.stamp)
        if ns not in seen:
            seen.add(ns)
            out.append(m)
    return out


def _run(domain: int) -> tuple[list, list]:
    common = {'lockstep': True, 'use_sim_time': True}
    procs = [
        start_node('smc_tracker.ros.controller_node', CONFIG, domain, extra_params=common),
        start_node('smc_tracker.ros.reference_node', CONFIG, domain,
                   extra_params={**common, 'duration': DURATION, 'trajectory': 'circle'}),
    ]
    k_steps = int(round(DURATION / 0.01))
    try:
        with TestGraph(domain) as g:
            odom = g.subscribe('odom', Odometry)
            truth = g.subscribe('ground_truth', Odometry)
            g.subscribe('controller_state', Float64MultiArray)
            assert wait_for_controller(g, 30.0)
            procs.append(start_node(
                'smc_tracker.ros.physical_robot_node', CONFIG, domain,
                extra_params={**common, 'publish_clock': True, 'max_duration': DURATION,
                              'lockstep_subscribers': 3, **ON_CIRCLE}))
            g.wait_for_messages('odom', k_steps + 1, 60.0)
            wait_for(lambda: len(truth) >= k_steps + 1, 10.0, g.spin_once)
            time.sleep(0.3)
            g.spin_for(0.3)
    finally:
        outs = []
        for p in procs:
            stop_node(p)
            outs.append(p.communicate()[0])
        for p, out in zip(procs, outs):
            assert p.returncode == 0, out
    return _first_per_stamp(odom), _first_per_stamp(truth)


def _rows(msgs: list) -> list[tuple[int, tuple[float, ...]]]:
    return [decode.odom_to_state(m) for m in msgs]


@pytest.mark.load_tolerant   # a lockstep run: no timing in it
def test_two_lockstep_runs_are_identical_and_equal_the_in_process_chain() -> None:
    with claim_domain() as domain:
        odom_a, truth_a = _run(domain)
        odom_b, truth_b = _run(domain)
    k_steps = int(round(DURATION / 0.01))
    assert len(odom_a) == k_steps + 1 and len(truth_a) == k_steps + 1
    stamps = [s for s, _ in _rows(odom_a)]
    assert stamps == [ifc.sec_to_ns(k * 0.01) for k in range(k_steps + 1)]
    assert _rows(odom_a) == _rows(odom_b)
    assert _rows(truth_a) == _rows(truth_b)
    # the same loops chained in-process (the messages' quaternions included)
    from smc_tracker.physical.drive import drive
    from smc_tracker.physical.loop import physical_loop_from_flat
    cfg = load_config(CONFIG)
    loop = physical_loop_from_flat({**defaults('physical_robot'), **cfg.params['physical_robot'],
                                    'lockstep': True, **ON_CIRCLE})
    run = drive(loop, cfg.controller, Circle(duration=DURATION), DURATION,
                resolution=cfg.params['reference_publisher']['trajectory_resolution'])
    ros = [st for _, st in _rows(odom_a)]
    err = max(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(ros, run.odom))
    assert err <= 1e-9, err
    moved = math.hypot(ros[-1][0] - ros[0][0], ros[-1][1] - ros[0][1])
    assert moved > 0.75 * DURATION     # DURATION at 1 m/s on the circle of radius 2 m
