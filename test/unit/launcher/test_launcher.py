"""
The graph launcher without DDS: node command lines, the stop order and escalation, a run's spec.

The processes here are small Python children, not nodes: one that exits on
SIGINT, one that ignores SIGINT (stopped by SIGTERM), and one that reports
whether the process stopped before it was still there when its own SIGINT
came (the groups are stopped one after the other).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest
from smc_tracker.cli import run as run_graph
from smc_tracker.errors import BadInputError
from smc_tracker.launcher import GraphResult, GraphSpec, plan_graph
from smc_tracker.launcher.processes import node_command, start_node_process, stop_in_groups

READY = 'READY'   # printed as 'ready'.upper(): the log's first lines (the command) lack it
# a child that says it is ready, then sleeps; on SIGINT it prints whether pid argv[1] exists
WATCHER = f"""
import os, signal, sys, time
def on_int(*_):
    try:
        os.kill(int(sys.argv[1]), 0)
        print("other alive", flush=True)
    except ProcessLookupError:
        print("other gone", flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, on_int)
print("{READY.lower()}".upper(), flush=True)
time.sleep(120)
"""
DEAF = f"""
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
print("{READY.lower()}".upper(), flush=True)
time.sleep(120)
"""
POLITE = f"""
import sys, time
print("{READY.lower()}".upper(), flush=True)
try:
    time.sleep(120)
except KeyboardInterrupt:
    sys.exit(0)
"""


def _start(tmp_path: Path, name: str, code: str, *args: str) -> subprocess.Popen:
    log = tmp_path / f'{name}.log'
    proc = start_node_process(name, [sys.executable, '-c', code, *args], dict(os.environ),
                              log).proc
    while READY not in log.read_text():    # its signal handler is installed
        assert proc.poll() is None, log.read_text()
        time.sleep(0.01)
    return proc


def test_node_command_has_files_namespace_remaps_and_overrides() -> None:
    cmd = node_command('smc_tracker.ros.robot_node', ['a.yaml', Path('b.yaml')],
                       {'dt': 0.01, 'lockstep': True, 'topics': ['odom', 'cmd_vel'],
                        'name': "it's"}, namespace='/r1/', remaps=[('odom', 'odom2')],
                       before=['--namespaces', 'r1'])
    assert cmd[:3] == [sys.executable, '-m', 'smc_tracker.ros.robot_node']
    assert cmd[3:6] == ['--namespaces', 'r1', '--ros-args']
    assert cmd[6:10] == ['--params-file', 'a.yaml', '--params-file', 'b.yaml']
    assert cmd[10:14] == ['-r', '__ns:=/r1', '-r', 'odom:=odom2']
    assert cmd[14:] == ['-p', 'dt:=0.01', '-p', 'lockstep:=true', '-p',
                        "topics:=['odom', 'cmd_vel']", '-p', "name:='it''s'"]
    assert node_command('bench/x.py')[1:3] == ['bench/x.py', '--ros-args']


def test_groups_stop_in_order_and_a_deaf_process_gets_sigterm(tmp_path: Path) -> None:
    first = _start(tmp_path, 'first', POLITE)
    deaf = _start(tmp_path, 'deaf', DEAF)
    last = _start(tmp_path, 'last', WATCHER, str(first.pid))
    stop_in_groups([[first, deaf], [last]], timeout=0.5)
    assert first.returncode == 0
    assert deaf.returncode == -signal.SIGTERM       # SIGINT ignored: SIGTERM after the timeout
    assert last.returncode == 0
    # the second group's SIGINT came once the first group had exited (and been reaped)
    assert 'other gone' in (tmp_path / 'last.log').read_text()


def test_the_watcher_can_see_a_live_process(tmp_path: Path) -> None:
    """The order check above can fail: stopped together, the watcher sees the other alive."""
    other = _start(tmp_path, 'other', DEAF)
    last = _start(tmp_path, 'last', WATCHER, str(other.pid))
    stop_in_groups([[last, other]], timeout=0.5)
    assert 'other alive' in (tmp_path / 'last.log').read_text()


def test_spec_from_the_cli_namespace_keeps_every_option() -> None:
    parser = argparse.ArgumentParser()
    run_graph.add_arguments(parser)
    args = parser.parse_args(['--lockstep', '--duration', '2', '--namespace', 'a',
                              '--robot', 'physical', '--managed', '--storage', 'sqlite3',
                              '--domain-id', '5', '--initial-pose', '1,2,0.5'])
    spec = GraphSpec.from_namespace(args)
    assert (spec.lockstep, spec.duration, spec.namespace, spec.robot, spec.managed,
            spec.storage, spec.domain_id, spec.initial_pose, spec.rt_priority) == (
        True, 2.0, 'a', 'physical', True, 'sqlite3', 5, '1,2,0.5', 0)


@pytest.mark.ros   # the plan reads the recorder's topic table (rclpy)
@pytest.mark.load_tolerant   # no DDS, no node started
def test_plan_refuses_bad_input_naming_it(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match="--robot must be one of sim, physical, got 'toy'"):
        plan_graph(GraphSpec(robot='toy', bag=tmp_path / 'b', domain_id=5))
    with pytest.raises(BadInputError, match='--initial-pose'):
        plan_graph(GraphSpec(initial_pose=(1.0, 2.0), bag=tmp_path / 'b', domain_id=5))
    (tmp_path / 'b').mkdir()
    with pytest.raises(BadInputError, match='exists already'):
        plan_graph(GraphSpec(bag=tmp_path / 'b', domain_id=5))


@pytest.mark.ros
@pytest.mark.load_tolerant   # no DDS, no node started
def test_plan_takes_a_pose_as_numbers(tmp_path: Path) -> None:
    plan = plan_graph(GraphSpec(initial_pose=(1.0, -2.0, 0.5), bag=tmp_path / 'b',
                                domain_id=5, duration=3.0))
    over = plan.overrides['sim_robot']
    assert (over['initial.x'], over['initial.y'], over['initial.theta']) == (1.0, -2.0, 0.5)
    assert plan.duration == 3.0 and plan.domain_id == 5 and not plan.namespaces
    assert not (tmp_path / 'b').exists()    # planning starts and writes nothing


def test_result_names_the_nodes_that_did_not_stop_cleanly(tmp_path: Path) -> None:
    res = GraphResult(tmp_path, tmp_path, {'bag_recorder': 0, 'sim_robot': -signal.SIGINT,
                                           'smc_controller': 130, 'reference_publisher': 1,
                                           'fleet': -signal.SIGKILL})
    assert res.bad_codes == {'reference_publisher': 1, 'fleet': -signal.SIGKILL}
