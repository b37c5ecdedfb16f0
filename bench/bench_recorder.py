"""
Recorder throughput: odometry-sized messages per second written with nothing dropped.

A publisher process (this script with ``--publisher``) sends ``count``
``nav_msgs/Odometry`` messages (the robot's own, covariances filled: 724
bytes of CDR) on ``odom`` at a fixed rate, pre-serialized (``publish`` of
bytes, so the publisher is not the limit), reliable, depth 1000, and waits
until every message is acknowledged. ``bag_recorder`` (the package node, as
it is) records ``odom`` to a bag. The messages in the bag are counted
against the messages sent; the recorder's own write rate is the count over
the span of the bag's receive timestamps. Sweep of rates, both storages;
then, at 5,000 and 10,000 msg/s, the same node spun by a SingleThreadedExecutor
(``bench/proto_recorder.py``, the recorder's executor before the change),
as a baseline measured in the same run.

Run: ``python bench/bench_recorder.py [--quick | --smoke] [--out-dir DIR]``
(``--smoke``: the quick runs, the mcap one profiled: the script runs and
writes its file).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import ros_common as rc  # type: ignore[import-not-found]  # noqa: E402

DOMAIN = 162
RATES = (2000, 5000, 10000, 20000)
GOAL_MSG_S = 10000
STORAGES = ('mcap', 'sqlite3')
PROTO = str(rc.BENCH_DIR / 'proto_recorder.py')
VARIANTS = {   # name -> (recorder target, environment)
    'node (EventsExecutor)': ('smc_tracker.ros.recorder_node', {}),
    'baseline: SingleThreadedExecutor': (PROTO, {'SMC_PROTO_EXECUTOR': 'single'}),
}
BASELINE = 'node (EventsExecutor)'


def odom_bytes() -> bytes:
    """One odometry message of the robot (``wire.encode.state_to_odom``), serialized."""
    from rclpy.serialization import serialize_message
    from smc_tracker.wire import encode
    return bytes(serialize_message(encode.state_to_odom((1.0, 2.0, 0.3, 0.5, 0.1),
                                                        1_700_000_000_123_456_789)))


def publisher_main(domain: int, rate: float, count: int, depth: int) -> int:
    """Run the publisher process: wait for the recorder, send ``count`` at ``rate``, print JSON."""
    import os
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from nav_msgs.msg import Odometry
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_odom_publisher', context=ctx, enable_rosout=False,
                             start_parameter_services=False)
    pub = node.create_publisher(Odometry, 'odom',
                                QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 60.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        time.sleep(0.05)
    matched = pub.get_subscription_count()
    time.sleep(0.5)  # both sides matched
    data = odom_bytes()
    pc = time.perf_counter
    t0 = pc()
    sent = 0
    while sent < count:
        due = min(count, int((pc() - t0) * rate) + 1)
        while sent < due:
            pub.publish(data)
            sent += 1
        if sent < count:
            ahead = sent / rate - (pc() - t0)
            if ahead > 0.0005:
                time.sleep(ahead)
    t1 = pc()
    acked = pub.wait_for_all_acked(Duration(seconds=30.0))
    print(json.dumps({'sent': sent, 'send_s': t1 - t0, 'acked': bool(acked),
                      'matched': matched, 'bytes': len(data)}), flush=True)
    node.destroy_node()
    ctx.try_shutdown()
    return 0


def _bag_count(bag: Path) -> int:
    """Return the message count of the provisional or final ``metadata.yaml`` (0 if none)."""
    import yaml
    try:
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        return int(meta['rosbag2_bagfile_information']['message_count'])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return 0


def _read_bag(bag: Path) -> tuple[int, list[int], dict[str, str]]:
    import yaml
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    try:
        with Reader(bag) as r:
            stamps = [t for _c, t, _d in r.messages()]
    except (ReaderError, OSError):
        stamps = []  # not closed (the recorder was killed): counted as all dropped
    try:
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        custom = dict(meta['rosbag2_bagfile_information'].get('custom_data') or {})
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        custom = {}
    return len(stamps), stamps, custom


def run_one(storage: str, rate: float, seconds: float, work: Path,
            domain: int | None = None, variant: str = BASELINE,
            profile: bool = False) -> dict[str, Any]:
    """Record ``rate`` x ``seconds`` odometry messages; counts sent / in the bag, rates."""
    domain = DOMAIN if domain is None else domain
    count = max(1, int(rate * seconds))
    tag = f'{storage}_{int(rate)}_{list(VARIANTS).index(variant)}{"_prof" if profile else ""}'
    bag = work / tag
    target, env = VARIANTS[variant]
    prof = work / f'{tag}.prof' if profile else None
    load_before = rc.load_average()
    with rc.NodeProcs(domain, work / f'logs_{tag}', params_file=None) as procs:
        procs.start('bag_recorder', target,
                    {'bag_path': str(bag), 'storage': storage, 'topics': ['odom'],
                     'flush_interval': 1.0}, env_extra=env, profile_to=prof)
        pub = subprocess.run(
            [sys.executable, __file__, '--publisher', '--domain', str(domain), '--rate',
             str(rate), '--count', str(count)], env=rc.ros_env(domain), capture_output=True,
            text=True, timeout=180, check=False)
        try:
            info = json.loads(pub.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            msg = f'publisher failed: {pub.stdout} {pub.stderr} {procs.log_tail("bag_recorder")}'
            raise RuntimeError(msg) from None
        # the recorder may still be taking queued messages: wait until its flushed count
        # reaches the count sent or stops growing for two flush intervals
        last, still, end = -1, 0, time.monotonic() + 60.0
        while time.monotonic() < end:
            n = _bag_count(bag)
            if n >= info['sent']:
                break
            still = still + 1 if n == last else 0
            if still >= 4:
                break
            last = n
            time.sleep(0.5)
        codes = procs.stop()
    in_bag, stamps, custom = _read_bag(bag)
    span = (max(stamps) - min(stamps)) / 1e9 if len(stamps) > 1 else float('nan')
    out = {'storage': storage, 'variant': variant, 'target_rate': rate, 'sent': info['sent'],
           'sent_rate': info['sent'] / info['send_s'] if info['send_s'] > 0 else float('nan'),
           'acked': info['acked'], 'in_bag': in_bag, 'dropped': info['sent'] - in_bag,
           'written_rate': (in_bag - 1) / span if span and span > 0 else float('nan'),
           'message_bytes': info['bytes'], 'recorder_exit': codes.get('bag_recorder'),
           'custom_data': custom, 'load_before': load_before, 'load_after': rc.load_average()}
    out['no_drop'] = out['dropped'] == 0
    out['bag_readable'] = bool(stamps) or info['sent'] == 0
    if prof is not None:
        from bench_ros_loop import _profile_top  # type: ignore[import-not-found]
        out['profile'] = _profile_top(prof, 15)
    shutil.rmtree(bag, ignore_errors=True)
    return out


HEADERS = ['recorder', 'storage', 'target msg/s', 'sent msg/s', 'sent', 'in bag', 'dropped',
           'recorder written msg/s', 'nothing dropped', 'load 1 min before/after']


def _row(r: dict[str, Any]) -> list[Any]:
    return [r['variant'], r['storage'], int(r['target_rate']), r['sent_rate'], r['sent'],
            r['in_bag'],
            r['dropped'], r['written_rate'], 'yes' if r['no_drop'] else 'no',
            f'{r["load_before"][0]}/{r["load_after"][0]}']


def run(quick: bool = False, out_dir: Path | None = None, seconds: float | None = None,
        rates: tuple[float, ...] | None = None, smoke: bool = False) -> dict[str, Any]:
    """
    Sweep the rates for both storages; the best drop-free rate per storage.

    ``smoke``: the quick run with one rate, its mcap run the profiled one.
    """
    quick = quick or smoke
    secs = seconds if seconds is not None else (0.5 if quick else 2.0)
    rates = rates if rates is not None else ((1000.0,) if quick else RATES)
    if smoke and len(rates) != 1:
        msg = f'--smoke runs one rate, got rates {list(rates)}'
        raise ValueError(msg)
    work = Path(tempfile.mkdtemp(prefix='bench_recorder_'))
    rows = []
    for storage in STORAGES:
        for rate in rates:
            r = run_one(storage, rate, secs, work, profile=smoke and storage == 'mcap')
            rows.append(r)
            print(common.table(HEADERS, [_row(r)]), flush=True)
    proto_rows = []   # the previous executor, measured in the same run
    ev = list(VARIANTS)[1]
    plan = [(ev, s, r) for s in STORAGES for r in rates if 5000 <= r <= 10000]
    for variant, storage, rate in ([] if quick else plan):
        r = run_one(storage, rate, secs, work, variant=variant)
        proto_rows.append(r)
        print(common.table(HEADERS, [_row(r)]), flush=True)
    if smoke:
        prof = rows[STORAGES.index('mcap')]
    else:
        prof = run_one('mcap', rates[-1], secs, work, profile=True)
    best, best_proto = {}, {}
    for storage in STORAGES:
        ok = [r for r in rows if r['storage'] == storage and r['no_drop']]
        best[storage] = max((r['sent_rate'] for r in ok), default=None)
        ok = [r for r in proto_rows if r['storage'] == storage and r['no_drop']]
        best_proto[storage] = max((r['sent_rate'] for r in ok), default=None)
    goal = {'msg_per_s': GOAL_MSG_S, 'best_drop_free_sent_rate': best,
            'single_threaded_best_drop_free_sent_rate': best_proto,
            'met_per_storage': {s: bool(b is not None and b >= GOAL_MSG_S)
                                for s, b in best.items()}}
    goal['met'] = all(goal['met_per_storage'].values())
    data = {'goal': goal, 'settings': {'rates': list(rates), 'seconds_per_run': secs,
                                       'publisher_qos': 'reliable, keep last 1000',
                                       'recorder_queue_depth': 1000, 'flush_interval_s': 1.0,
                                       'domain_id': DOMAIN, 'quick': quick,
                                       **({'smoke': True} if smoke else {})},
            'rows': rows, 'single_threaded': proto_rows,
            'profile': {'storage': 'mcap', 'target_rate': prof['target_rate'],
                        'dropped': prof['dropped'], 'top': prof.get('profile', [])}}
    shutil.rmtree(work, ignore_errors=True)
    path = common.write_json('recorder', data, out_dir)
    print('\n## Recorder (odometry-sized messages)')
    print(common.table(HEADERS, [_row(r) for r in rows + proto_rows]))
    print(f'\n### cProfile bag_recorder, mcap, {prof["target_rate"]:.0f} msg/s '
          '(own time, share of busy time)')
    print(common.table(['function', 'calls', 'tottime s', 'share %'],
                       [[x['function'], x['calls'], x['tottime_s'], 100 * x['share']]
                        for x in prof.get('profile', [])[:10]]))
    for s, b in best.items():
        print(f'{s}: best drop-free {b} msg/s (goal {GOAL_MSG_S}): '
              f'{"MET" if goal["met_per_storage"][s] else "NOT MET"}')
    print(f'wrote {path}')
    return data


def main(argv: list[str] | None = None) -> int:
    """Command line (``--publisher`` is the helper process)."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='one short run per storage')
    ap.add_argument('--smoke', action='store_true', help='the quick runs, the mcap one profiled')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    ap.add_argument('--seconds', type=float, default=None, help='seconds of sending per run')
    ap.add_argument('--rates', type=float, nargs='*', default=None, help='rates [msg/s]')
    ap.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--domain', type=int, default=DOMAIN, help=argparse.SUPPRESS)
    ap.add_argument('--rate', type=float, default=1000.0, help=argparse.SUPPRESS)
    ap.add_argument('--count', type=int, default=1000, help=argparse.SUPPRESS)
    ap.add_argument('--depth', type=int, default=1000, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.publisher:
        return publisher_main(a.domain, a.rate, a.count, a.depth)
    run(a.quick, a.out_dir, a.seconds, tuple(a.rates) if a.rates else None, a.smoke)
    return 0


if __name__ == '__main__':
    sys.exit(main())
