"""
Replay pacing: how closely ``smc-tracker replay --rate 1`` reproduces a bag's timing.

A bag of 33 messages on three topics (odometry every 300 ms, the reference
100 ms and a ``/battery`` array 200 ms after it) is replayed as its own
process on a private domain (localhost discovery); a raw subscriber in this
process records, per message, the DDS source timestamp (when replay published
it) and the arrival time. The figures, per run: the relative error of each gap
between consecutive messages against the recorded gap, for the publish times
and for the arrival times, and the replayed span against the recorded one.

``python bench/bench_replay.py --runs 5`` writes ``bench/results/replay.json``.
The test (``test/ros/test_replay.py``) checks the messages, their order and
bytes, and that none is published before its recorded offset; the pacing
error is this measurement's.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / 'test' / 'support'))
import bagfactory as bf  # type: ignore[import-not-found]  # noqa: E402
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402
import ros_common  # type: ignore[import-not-found]  # noqa: E402


def one_run(bag: Path, expect: list[tuple[str, str, int, Any]], domain: int) -> dict[str, Any]:
    """Replay ``bag`` once; return the pacing figures of the messages received."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    got: list[tuple[str, float, float]] = []
    try:
        node = rclpy.create_node('replay_bench_listener', context=ctx)
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import MultiDOFJointTrajectory
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

        def listener(topic: str) -> Any:
            def callback(raw: bytes, info: Any) -> None:
                got.append((topic, 1e-9 * info['source_timestamp'],
                            1e-9 * info['received_timestamp']))
            return callback

        for topic, cls in (('/odom', Odometry), ('/reference', MultiDOFJointTrajectory),
                           ('/battery', Float64MultiArray)):
            node.create_subscription(cls, topic, listener(topic), qos, raw=True)
        proc = subprocess.Popen(
            [sys.executable, '-m', 'smc_tracker.cli', 'replay', str(bag), '--rate', '1',
             '--wait-for-subscribers', '20'],
            env=ros_common.ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and (proc.poll() is None or len(got) < len(expect)):
            ex.spin_once(timeout_sec=0.002)
        proc.communicate(timeout=20)
    finally:
        rclpy.shutdown(context=ctx)
    rec_gap = np.diff([ns for _, _, ns, _ in expect]) * 1e-9
    n = min(len(got), len(expect))
    pub_gap = np.diff([ts for _, ts, _ in got[:n]])
    arr_gap = np.diff([tr for _, _, tr in got[:n]])
    rel = np.abs(pub_gap - rec_gap[:n - 1]) / rec_gap[:n - 1]
    rel_arr = np.abs(arr_gap - rec_gap[:n - 1]) / rec_gap[:n - 1]
    return {'messages': len(expect), 'received': len(got), 'exit_code': proc.returncode,
            'publish_gap_rel_error_median': float(np.median(rel)),
            'publish_gap_rel_error_max': float(rel.max()),
            'arrival_gap_rel_error_median': float(np.median(rel_arr)),
            'arrival_gap_rel_error_max': float(rel_arr.max()),
            'span_error_s': float((got[n - 1][1] - got[0][1]) - (expect[n - 1][2] - expect[0][2])
                                  * 1e-9),
            'load_average': ros_common.load_average()}


def main() -> int:
    """Run the measurement and write its results file."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--out-dir', type=Path, default=None)
    args = ap.parse_args()
    domain = ros_common.DOMAIN_FIRST + 7
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        expect = bf.replay_bag(bag)
        for i in range(args.runs):
            rows.append(one_run(bag, expect, domain))
            r = rows[-1]
            print(f"run {i}: {r['received']}/{r['messages']} messages, publish-gap error "
                  f"median {r['publish_gap_rel_error_median']:.4f} max "
                  f"{r['publish_gap_rel_error_max']:.4f}, arrival median "
                  f"{r['arrival_gap_rel_error_median']:.4f}, span error "
                  f"{1e3 * r['span_error_s']:.2f} ms")
    path = common.write_json('replay', {
        'settings': {'messages': len(expect), 'recorded_gaps_s': [0.1], 'rate': 1.0,
                     'runs': args.runs},
        'runs': rows}, args.out_dir)
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
