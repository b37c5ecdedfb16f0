"""
``smc-tracker replay``: republish over DDS (checked by a subscriber), and re-evaluation.

The republish test runs replay as a separate process on a private domain
(a claimed ROS_DOMAIN_ID, localhost discovery only) and subscribes, raw, to every
topic of the bag from this process.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

import bagfactory as bf
import numpy as np
import pytest

from smc_tracker.analysis.reevaluate import reevaluate
from smc_tracker.bag.read import read_run
from smc_tracker.cli.main import main as cli_main

# every test here talks over rclpy/DDS; counts, order and a one-sided bound only
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

ROOT = Path(__file__).resolve().parents[2]


def test_replay_publishes_the_same_messages_none_before_its_recorded_time(
        tmp_path: Path, ros_domain: int) -> None:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    msgs = bf.replay_bag(tmp_path / 'bag')
    expect = [(topic, bf.TS.serialize_cdr(m, typ), ns) for topic, typ, ns, m in msgs]
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    got: list[tuple[str, bytes, float, float]] = []
    try:
        node = rclpy.create_node('replay_test_listener', context=ctx)
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import MultiDOFJointTrajectory
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

        def listener(topic: str) -> Any:
            def callback(raw: bytes, info: Any) -> None:
                got.append((topic, raw, 1e-9 * info['source_timestamp'],
                            1e-9 * info['received_timestamp']))
            return callback

        for topic, cls in (('/odom', Odometry), ('/reference', MultiDOFJointTrajectory),
                           ('/battery', Float64MultiArray)):
            node.create_subscription(cls, topic, listener(topic), qos, raw=True)
        proc = subprocess.Popen(
            [sys.executable, '-m', 'smc_tracker.cli', 'replay', str(tmp_path / 'bag'),
             '--rate', '1', '--wait-for-subscribers', '60'],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 120.0   # a hang
        while time.monotonic() < deadline and (proc.poll() is None or len(got) < len(expect)):
            ex.spin_once(timeout_sec=0.002)
            if proc.poll() is not None and len(got) >= len(expect):
                break
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
    finally:
        rclpy.shutdown(context=ctx)
    assert 'published %d messages' % len(expect) in out
    assert len(got) == len(expect)
    # in the order replay published them (DDS source timestamps): callbacks of three topics
    # may run in another order in the listener's executor
    got.sort(key=lambda g: g[2])
    assert [(t, bytes(raw)) for t, raw, _, _ in got] == [(t, raw) for t, raw, _ in expect]
    # one-sided: no message is published before its recorded offset from the first, less the
    # first one's own delay after replay's start (unseen here, a few ms on a loaded machine:
    # the slack is half the bag's shortest gap, 100 ms; a replay that ignored the recorded
    # times would be up to 2.9 s early). A loaded machine may publish late; how close the
    # pacing is, is bench/bench_replay.py's
    rec_off = (np.array([ns for _, _, ns in expect]) - expect[0][2]) * 1e-9
    pub_off = np.array([ts for _, _, ts, _ in got]) - got[0][2]
    early = rec_off - pub_off
    assert np.diff(rec_off).min() == pytest.approx(0.1)
    assert early.max() < 0.05, (int(np.argmax(early)), float(early.max()))


@pytest.fixture(scope='module')
def sign_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a bag of a run recorded with the sign law (18)."""
    run, _ = bf.simulated_run(law='sign', duration=1.5, dt=0.005)
    return bf.write_bag(tmp_path_factory.mktemp('re') / 'sign', bf.run_messages(run), 'sqlite3')


def test_reevaluate_same_law_is_zero(sign_bag: Path) -> None:
    from smc_tracker.core.controllers import ControllerParams
    run = read_run(sign_bag)
    rep = reevaluate(run, ControllerParams(law='sign', dt=0.005), tolerance=1e-6)
    assert rep['compared_with'] == '/controller_state'
    assert rep['steps'] == len(run.state)
    for name in ('tau_r', 'tau_l', 'u1', 'u2', 's1', 's2'):
        assert rep['signals'][name]['max_abs'] < 1e-9, name
        assert rep['signals'][name]['first_over_tolerance_s'] is None


def test_reevaluate_other_law_differs(sign_bag: Path) -> None:
    from smc_tracker.core.controllers import ControllerParams
    run = read_run(sign_bag)
    rep = reevaluate(run, ControllerParams(law='proposed', dt=0.005), tolerance=1e-6)
    assert rep['signals']['tau_r']['max_abs'] > 0.1
    # both laws ask more than tau_max = 1.8 N m while the robot accelerates towards the 5 m/s
    # reference from rest (0.185 s): cut to the same torques there, they differ after it
    assert 0.0 < rep['signals']['tau_r']['first_over_tolerance_s'] < 0.25
    # the surfaces are the same function of the state: s1 agrees even under another law
    assert rep['signals']['s1']['max_abs'] < 1e-9


def test_reevaluate_without_controller_state_uses_torques(tmp_path: Path) -> None:
    run, _ = bf.simulated_run(law='power', duration=1.0, dt=0.005)
    bag = bf.write_bag(tmp_path / 'nostate', bf.run_messages(run, state=False), 'mcap')
    rc = cli_main(['replay', str(bag), '--reevaluate', '--law', 'power', '--json',
                   str(tmp_path / 're.json')])
    assert rc == 0
    import json
    rep = json.loads((tmp_path / 're.json').read_text())
    assert rep['compared_with'] == '/wheel_torques'
    assert rep['signals']['tau_l']['max_abs'] < 1e-9
    rc = cli_main(['replay', str(bag), '--reevaluate', '--law', 'sign', '--json',
                   str(tmp_path / 're2.json')])
    rep = json.loads((tmp_path / 're2.json').read_text())
    assert rep['signals']['tau_l']['max_abs'] > 0.01


def test_replay_bad_rate_is_exit_code_2(sign_bag: Path, capsys: pytest.CaptureFixture) -> None:
    assert cli_main(['replay', str(sign_bag), '--rate', '0']) == 2
    assert '--rate' in capsys.readouterr().err
