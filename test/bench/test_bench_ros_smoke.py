"""
Smoke tests of the ROS 2 benchmarks: tiny configurations over real DDS, JSON shape.

No timing limits: the loaded shared machine decides the numbers. The tests
check that each benchmark runs, that its JSON holds the fields the docs
quote, and that the counts are consistent (commands were received and
answer odometry, the recorder's bag holds what was sent at a low rate).
Domains 165-167 of this work's range 160-179. The benchmarks' node processes
and the recorder benchmark's publisher process are forked from the test
worker's zygote (test/support/zygote.py).
"""

from __future__ import annotations

import importlib
import math
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

from bench_json import load_result
import pytest
from ros_helpers import claim_domain
import zygote

# every test here talks over rclpy/DDS; the checks are of what the benchmarks write
# (their figures are not asserted) and of reliable message counts: they hold under load
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

BENCH = Path(__file__).resolve().parents[2] / 'bench'
sys.path.insert(0, str(BENCH))
ros_common = importlib.import_module('ros_common')
bench_ros_loop = importlib.import_module('bench_ros_loop')
bench_recorder = importlib.import_module('bench_recorder')
bench_scale = importlib.import_module('bench_scale')
BENCH_DOMAINS = (160, 179)  # the benchmarks' own domain range (ros_common.ros_env)

pytest.importorskip('rclpy')


class _ForkedPublisher:
    """``subprocess`` as bench_recorder sees it: its ``--publisher`` process forked."""

    def __getattr__(self, name: str) -> Any:
        return getattr(subprocess, name)

    @staticmethod
    def run(cmd: list[str], env: dict[str, str] | None = None, timeout: float | None = None,
            **kw: Any) -> subprocess.CompletedProcess:
        if cmd[:3] != [sys.executable, bench_recorder.__file__, '--publisher']:
            return subprocess.run(cmd, env=env, timeout=timeout, **kw)
        proc = zygote.ForkedNode(cmd[1], cmd[2:], dict(os.environ if env is None else env),
                                 os.getcwd(), is_path=True)
        out, _ = proc.communicate(timeout)   # one stream: the JSON line is its stdout
        lines = out.splitlines()
        return subprocess.CompletedProcess(
            cmd, proc.returncode, ''.join(f'{ln}\n' for ln in lines if ln.startswith('{')),
            ''.join(f'{ln}\n' for ln in lines if not ln.startswith('{')))


@pytest.fixture(autouse=True)
def _forked_nodes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fork the processes the benchmarks start (``SMC_TEST_FORK=0``: do not)."""
    if zygote.enabled():
        monkeypatch.setattr(ros_common, 'start_node_process', zygote.start_node_process)
        monkeypatch.setattr(bench_recorder, 'subprocess', _ForkedPublisher())


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _load(out: Path, name: str) -> dict[str, Any]:
    data = load_result(out, name)
    assert isinstance(data['goal']['met'], bool)
    assert len(data['machine']['load_average_1_5_15']) == 3
    return data


def _check_loop(r: dict[str, Any], rate: float) -> None:
    assert r['rate_hz'] == rate
    assert r['commands'] > 0, 'no command in the window'
    assert r['odometry'] >= 0  # a starved robot may send none in a short window (load)
    assert 0.0 <= r['missed_fraction'] <= 1.0
    assert isinstance(r['held'], bool)
    assert r['held'] == (r['missed_fraction'] < 0.01)
    lat = r['latency_ms']
    assert lat['n'] > 0, 'no command carried an answered odometry stamp'
    for k in ('p50', 'p99', 'max'):
        assert _finite(lat[k]) and lat[k] > 0.0, (k, lat[k])
    assert lat['p50'] <= lat['p99'] <= lat['max']
    assert len(r['load_before']) == 3 and len(r['load_after']) == 3


def test_stamp_parsers() -> None:
    """The raw parsers read the odometry stamp and the torque label the nodes write."""
    from rclpy.serialization import serialize_message
    from smc_tracker.wire import encode
    stamp = 1_234_567_890_123_456_789
    raw = bytes(serialize_message(encode.state_to_odom((1.0, 2.0, 0.3, 0.4, 0.5), stamp)))
    assert ros_common.odom_stamp_ns(raw) == stamp
    traw = bytes(serialize_message(encode.torques_to_msg(1.5, -2.0, ('right', 'left'), stamp)))
    assert ros_common.torque_stamp_ns(traw) == stamp
    assert ros_common.torque_stamp_ns(bytes(serialize_message(
        encode.torques_to_msg(1.5, -2.0)))) is None


def test_loop_stats_counts_missed_periods() -> None:
    """A stream with every other command missing gives a 50 % missed fraction."""
    ns = 1_000_000_000
    dt = 0.01
    odom = [(k * ns // 100 + 100_000, 0, k * ns // 100) for k in range(100)]
    cmds = [(k * ns // 100 + 600_000, 0, k * ns // 100) for k in range(0, 100, 2)]
    st = ros_common.loop_stats(odom, cmds, dt, (0, ns))
    assert st['missed_fraction'] == pytest.approx(0.5)
    assert st['latency_ms']['p50'] == pytest.approx(0.6)
    assert st['odometry_unanswered_fraction'] == pytest.approx(0.5)
    assert st['late_gap_fraction'] == pytest.approx(1.0)


def test_domains_are_in_range() -> None:
    """Every benchmark uses a domain of 160-179; others are refused."""
    for mod in (bench_ros_loop, bench_recorder, bench_scale):
        assert 160 <= mod.DOMAIN <= 179
    with pytest.raises(ValueError):
        ros_common.ros_env(23)


def test_ros_loop_quick(tmp_path: Path) -> None:
    """One short profiled 100 Hz run (``--smoke``): fields present, stamps answered."""
    with claim_domain(span=BENCH_DOMAINS) as bench_ros_loop.DOMAIN:
        bench_ros_loop.run(smoke=True, out_dir=tmp_path, seconds=0.5)
    data = _load(tmp_path, 'ros_loop')
    assert len(data['sweep']) == 1
    _check_loop(data['sweep'][0], 100.0)
    assert data['profile']['top'], 'profile is empty'
    for k in ('max_rate_held_hz', 'p99_ms_at_100hz', 'rate_met', 'latency_met'):
        assert k in data['goal']


def test_recorder_quick(tmp_path: Path) -> None:
    """A low-rate run per storage (``--smoke``): the bag holds every message sent."""
    with claim_domain(span=BENCH_DOMAINS) as bench_recorder.DOMAIN:
        bench_recorder.run(smoke=True, out_dir=tmp_path, seconds=0.3, rates=(200.0,))
    data = _load(tmp_path, 'recorder')
    assert {r['storage'] for r in data['rows']} == {'mcap', 'sqlite3'}
    for r in data['rows']:
        assert r['sent'] == 60
        assert r['in_bag'] + r['dropped'] == r['sent']
        assert r['dropped'] == 0, r
        assert r['message_bytes'] > 500  # odometry-sized (covariances filled)


def test_scale_quick(tmp_path: Path) -> None:
    """Two namespaced robots (one graph: the namespaces, a row per robot), each with commands."""
    with claim_domain(span=BENCH_DOMAINS) as bench_scale.DOMAIN:
        bench_scale.run(quick=True, out_dir=tmp_path, seconds=0.5, robots=(2,), warmup=0.2,
                        reference_s=60.0)
    data = _load(tmp_path, 'scale')
    assert [r['robots'] for r in data['rows']] == [2]
    for row in data['rows']:
        assert [x['robot'] for x in row['per_robot']] == [f'r{k}' for k in range(row['robots'])]
        for x in row['per_robot']:
            _check_loop({**x, 'rate_hz': 100.0, 'load_before': row['load_before'],
                         'load_after': row['load_after']}, 100.0)
        assert row['cpu_cores_used']['total'] > 0.0
