"""
``smc-tracker run --lockstep`` gives the recorder queues deeper than the publishers'.

In lockstep the graph runs as fast as the CPU allows; a recorder reading the
per-period streams with the real-time depth (10) lost odometry under load
(1573 of 1808 periods recorded in one run beside two busy loops, and the
bag's metrics then differed from the offline run by 3 %). These tests check
the depth rule and that ``run`` hands it to the recorder, with the graph's
processes replaced: no DDS, but ``run`` reads the recorder's topic table, which
imports rclpy (marker ``ros``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pytest

from smc_tracker.cli import run as run_graph
from smc_tracker.interface import LOCKSTEP_RECORDER_DEPTH, qos_stream
from smc_tracker.launcher import params
from smc_tracker.launcher import run as launcher_run

pytestmark = pytest.mark.load_tolerant   # no DDS: the overrides run hands to launch


def test_streams_get_the_lockstep_depth_latched_topics_do_not() -> None:
    deep = LOCKSTEP_RECORDER_DEPTH
    assert deep > qos_stream(True).depth   # deeper than the writers (a late reader's backlog)
    assert params.lockstep_depth('reliable,volatile,10') == f'reliable,volatile,{deep}'
    assert params.lockstep_depth('best_effort,volatile,10') == f'best_effort,volatile,{deep}'
    assert params.lockstep_depth('reliable,transient_local,1') == 'reliable,transient_local,1'
    assert params.lockstep_depth(f'reliable,volatile,{deep * 2}') == \
        f'reliable,volatile,{deep * 2}'


class _NoMonitor:
    node = None
    state_count = 0

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id

    def watch(self, prefixes: Any) -> None:
        pass

    def close(self) -> None:
        pass


def _launched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str]
              ) -> dict[str, dict[str, Any]]:
    """Return the per-node overrides ``run`` hands to ``launch`` (no node started)."""
    seen: dict[str, dict[str, Any]] = {}

    def fake_launch(graph: Any, overrides: dict[str, dict[str, Any]], monitor: Any,
                    storage: str = 'mcap') -> None:
        seen.update(overrides)
        msg = 'stopped by the test'
        raise RuntimeError(msg)

    monkeypatch.setattr(launcher_run, 'GraphMonitor', _NoMonitor)
    monkeypatch.setattr(launcher_run, 'launch', fake_launch)
    parser = argparse.ArgumentParser()
    run_graph.add_arguments(parser)
    args = parser.parse_args(['--bag', str(tmp_path / 'bag'), '--domain-id', '7', '--quiet',
                              *extra])
    assert run_graph.main(args) == 1
    assert seen.get('bag_recorder'), 'the recorder was not configured'
    return seen


def _recorder_qos(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str]
                  ) -> list[str]:
    return list(_launched(tmp_path, monkeypatch, extra)['bag_recorder']['qos'])


def test_lockstep_readers_count_what_is_recorded() -> None:
    # the first command waits for the robot (+ the recorder of the command topic) and for
    # the monitor (+ the recorder of controller_state); a topic not recorded is not waited for
    want = {'lockstep_command_subscribers': 2, 'lockstep_state_subscribers': 2}
    assert params.lockstep_readers(None, 'torque') == want
    assert params.lockstep_readers(['/r1/cmd_vel', 'controller_state'], 'cmd_vel') == want
    assert params.lockstep_readers(['odom', 'cmd_vel'], 'torque') == {
        'lockstep_command_subscribers': 1, 'lockstep_state_subscribers': 1}
    assert params.lockstep_readers(['odom', 'wheel_torques'], 'torque') == {
        'lockstep_command_subscribers': 2, 'lockstep_state_subscribers': 1}


@pytest.mark.ros
def test_run_lockstep_waits_for_the_recorders_readers(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    ctl = _launched(tmp_path, monkeypatch, ['--lockstep'])['smc_controller']
    assert ctl['lockstep_command_subscribers'] == 2 and ctl['lockstep_state_subscribers'] == 2
    real_time = _launched(tmp_path / 'rt', monkeypatch, [])['smc_controller']
    assert 'lockstep_state_subscribers' not in real_time


@pytest.mark.ros
def test_run_lockstep_records_with_deep_queues(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    deep = LOCKSTEP_RECORDER_DEPTH
    qos = _recorder_qos(tmp_path, monkeypatch, ['--lockstep'])
    volatile = [q for q in qos if q.split(',')[1] == 'volatile']
    assert volatile and all(int(q.split(',')[2]) >= deep for q in volatile), qos
    assert any(q.split(',')[1] == 'transient_local' for q in qos)


@pytest.mark.ros
def test_real_time_run_keeps_the_publishers_depth(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    qos = _recorder_qos(tmp_path, monkeypatch, [])
    assert all(int(q.split(',')[2]) < qos_stream(True).depth for q in qos), qos
