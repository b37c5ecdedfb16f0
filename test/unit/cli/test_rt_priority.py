"""
``smc-tracker run --rt-priority N``: the control loop's processes under SCHED_FIFO.

The node processes are started by :meth:`launcher.graph.Graph.start`; here the
node modules are replaced by a probe module that prints the scheduling
policy and priority it runs with, so the test needs no ROS: the controller,
reference publisher, robot and fleet get SCHED_FIFO N, the recorder keeps
normal scheduling, and priority 0 changes nothing. Bad values are refused
before any process starts, naming the option and the value.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import pytest

from smc_tracker.cli import run as run_graph
from smc_tracker.errors import BadInputError
from smc_tracker.launcher import graph as launcher_graph
from smc_tracker.launcher.params import NODES
from smc_tracker.launcher.system import check_rt_priority

PROBE = ('import os\n'
         'print("policy", os.sched_getscheduler(0), "priority", '
         'os.sched_getparam(0).sched_priority, flush=True)\n')


def _fifo_allowed() -> bool:
    try:
        check_rt_priority(1)
    except BadInputError:
        return False
    return True


def _graph(tmp_path: Path, priority: int,
           monkeypatch: pytest.MonkeyPatch) -> launcher_graph.Graph:
    (tmp_path / 'sched_probe.py').write_text(PROBE)
    monkeypatch.setattr(launcher_graph, 'NODES', dict.fromkeys(NODES, 'sched_probe'))
    monkeypatch.setattr(launcher_graph, 'FLEET_MODULE', 'sched_probe')
    monkeypatch.setattr(launcher_graph, 'ROBOTS',
                        dict.fromkeys(launcher_graph.ROBOTS, 'sched_probe'))
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    params = tmp_path / 'params.yaml'
    params.write_text('{}\n')
    logs = tmp_path / 'logs'
    logs.mkdir()
    return launcher_graph.Graph(0, '', tmp_path / 'bag', logs, env, params, rt_priority=priority)


def _policies(graph: launcher_graph.Graph) -> dict[str, tuple[int, int]]:
    out = {}
    for gp in graph.procs:
        assert gp.proc.wait(timeout=30) == 0, gp.tail()
        words = gp.log.read_text().splitlines()[-1].split()
        out[gp.name] = (int(words[1]), int(words[3]))
    return out


@pytest.mark.skipif(not hasattr(os, 'SCHED_FIFO'), reason='Linux scheduling policies only')
def test_control_loop_runs_under_fifo_and_the_recorder_does_not(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if not _fifo_allowed():
        pytest.skip('this process may not use SCHED_FIFO (not root, no CAP_SYS_NICE)')
    graph = _graph(tmp_path, 12, monkeypatch)
    for name in [*NODES, 'fleet']:
        graph.start(name, {})
    got = _policies(graph)
    for name in launcher_graph.RT_NODES:
        assert got[name] == (os.SCHED_FIFO, 12), name
    assert got['bag_recorder'] == (os.SCHED_OTHER, 0)
    # the check restored this process's own scheduling
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_priority_zero_keeps_normal_scheduling(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    graph = _graph(tmp_path, 0, monkeypatch)
    graph.start('smc_controller', {})
    graph.start('sim_robot', {})
    assert set(_policies(graph).values()) == {(os.sched_getscheduler(0), 0)}


@pytest.mark.parametrize('bad', [-1, 100, 1000])
def test_out_of_range_priority_is_refused_naming_it(bad: int) -> None:
    with pytest.raises(BadInputError, match=rf'--rt-priority.*{bad}'):
        check_rt_priority(bad)


def test_the_option_parses_and_defaults_to_off() -> None:
    parser = argparse.ArgumentParser()
    run_graph.add_arguments(parser)
    assert parser.parse_args([]).rt_priority == 0
    assert parser.parse_args(['--rt-priority', '10']).rt_priority == 10


def test_run_refuses_a_bad_priority_before_starting_anything(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    run_graph.add_arguments(parser)
    args = parser.parse_args(['--rt-priority', '200', '--bag', str(tmp_path / 'b')])
    with pytest.raises(BadInputError, match='--rt-priority must be 0'):
        run_graph.main(args)
    assert not (tmp_path / 'b').exists()
