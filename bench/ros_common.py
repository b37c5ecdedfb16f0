"""
Shared helpers of the ROS 2 benchmarks: node processes, a raw probe, statistics.

Every process started here gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
a domain id of the range 160-179 (the benchmarks' own range), so no traffic
leaves the machine and DDS tests running beside it do not hear it.

The :class:`Probe` subscribes *raw* (no deserialization in Python) with the
message info, so the arrival time of a message is the middleware's
``received_timestamp`` (taken by Fast DDS when the sample arrives), not the
time the probe's executor got round to it: a busy probe does not bias the
latencies, as long as its queue does not overflow (depth 100000).
"""

from __future__ import annotations

import os
from pathlib import Path
import struct
import subprocess
import sys
import time
from typing import Any, Callable, Iterable, Mapping, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402
import numpy as np  # noqa: E402
from smc_tracker import interface as ifc  # noqa: E402
from smc_tracker.launcher.graph_probe import GraphProbe  # noqa: E402
from smc_tracker.launcher.params import namespaced_params_file  # noqa: E402
from smc_tracker.launcher.processes import (node_command, start_node_process,  # noqa: E402
                                            stop_in_groups)
from smc_tracker.launcher.system import node_env  # noqa: E402

REPO = common.REPO
CONFIG = REPO / 'config' / 'smc_tracker.yaml'
BENCH_DIR = Path(__file__).resolve().parent
DOMAIN_FIRST, DOMAIN_LAST = 160, 179   # the benchmarks' own ROS_DOMAIN_ID range
NS_PER_S = ifc.NS

__all__ = ['REPO', 'CONFIG', 'DOMAIN_FIRST', 'DOMAIN_LAST', 'ros_env', 'NodeProcs', 'Probe',
           'odom_stamp_ns', 'torque_stamp_ns', 'loop_stats', 'pct', 'load_average',
           'namespaced_config']


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a node process: localhost discovery, a domain of 160-179."""
    if not DOMAIN_FIRST <= domain_id <= DOMAIN_LAST:
        msg = f'domain id {domain_id} outside this benchmark range {DOMAIN_FIRST}-{DOMAIN_LAST}'
        raise ValueError(msg)
    env = node_env(domain_id)   # this checkout's smc_tracker (common puts it on sys.path)
    env.pop('ROS_STATIC_PEERS', None)
    env.update(extra or {})
    return env


def namespaced_config(out: Path, config: Path = CONFIG) -> Path:
    """Copy the package config with node keys ``/**/<node>`` (matches in any namespace)."""
    return namespaced_params_file(config, out)


class NodeProcs:
    """
    The node processes of one benchmark run (a context manager: stopped at exit).

    ``start(...)`` runs ``python -m module`` (or a script path) with
    ``--ros-args --params-file ... -p name:=value``; output goes to a log
    file in ``log_dir``.
    """

    def __init__(self, domain_id: int, log_dir: Path, params_file: Path | None = CONFIG,
                 env_extra: Mapping[str, str] | None = None) -> None:
        """Remember the domain, the log folder and the params file."""
        self.domain_id = domain_id
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.params_file = params_file
        self.env_extra = dict(env_extra or {})
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def __enter__(self) -> NodeProcs:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self, name: str, target: str, params: Mapping[str, Any] | None = None,
              ns: str = '', remaps: Iterable[tuple[str, str]] = (),
              env_extra: Mapping[str, str] | None = None, args: Sequence[str] = (),
              profile_to: Path | None = None) -> subprocess.Popen:
        """
        Start one node: ``target`` is a module (``a.b``) or a script path (``*.py``).

        ``profile_to``: run it under ``python -m cProfile -o FILE`` (the stats
        are written when the node exits on SIGINT).
        """
        cmd = node_command(target, [] if self.params_file is None else [self.params_file],
                           params, ns, remaps, args,
                           ['-m', 'cProfile', '-o', str(profile_to)] if profile_to else [])
        env = ros_env(self.domain_id, {**self.env_extra, **(env_extra or {})})
        log = self.log_dir / f'{name.replace("/", "_")}.log'
        proc = start_node_process(name, cmd, env, log, cwd=REPO).proc
        self.procs.append((name, proc))
        return proc

    def dead(self) -> list[str]:
        """Return the names of the processes that have exited."""
        return [n for n, p in self.procs if p.poll() is not None]

    def stop(self, timeout: float = 10.0, names: Iterable[str] | None = None) -> dict[str, int]:
        """SIGINT the processes (all, or ``names``), then SIGTERM / SIGKILL late ones; codes."""
        want = None if names is None else set(names)
        chosen = [(n, p) for n, p in self.procs if want is None or n in want]
        stop_in_groups([[p for _n, p in chosen]], timeout)
        return {n: int(p.returncode) for n, p in chosen}

    def main_thread_seconds(self, name: str) -> float | None:
        """CPU time (user + system) [s] of the main thread of process ``name`` (/proc)."""
        for n, p in self.procs:
            if n == name:
                return _stat_cpu_seconds(Path(f'/proc/{p.pid}/task/{p.pid}/stat'))
        return None

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time (user + system) [s] used so far by each live process (/proc)."""
        out = {}
        for n, p in self.procs:
            used = _stat_cpu_seconds(Path(f'/proc/{p.pid}/stat'))
            if used is not None:
                out[n] = used
        return out

    def measure_window(self, probe: Any, seconds: float
                       ) -> tuple[tuple[int, int], dict[str, float], dict[str, float]]:
        """Spin ``probe`` for ``seconds``: the window's (t0, t1) [ns] and the CPU before, after."""
        cpu0 = self.cpu_seconds()
        t0 = time.time_ns()
        probe.spin_for(seconds)
        t1 = time.time_ns()
        return (t0, t1), cpu0, self.cpu_seconds()

    def log_tail(self, name: str, n: int = 20) -> str:
        """Return the last ``n`` lines of a node's log."""
        try:
            lines = (self.log_dir / f'{name.replace("/", "_")}.log').read_text(
                errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(lines[-n:])


def _stat_cpu_seconds(stat: Path) -> float | None:
    """Return utime + stime [s] of a /proc ``stat`` file (a process or a thread); None: gone."""
    try:
        fields = stat.read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def odom_stamp_ns(raw: bytes) -> int:
    """
    Return ``header.stamp`` [ns] of a CDR-serialized message that starts with a Header.

    CDR: 4 bytes of encapsulation, then ``int32 sec``, ``uint32 nanosec``.
    """
    endian = '<' if raw[1] == 1 else '>'
    sec, nsec = struct.unpack_from(endian + 'iI', raw, 4)
    return sec * NS_PER_S + nsec


_LABEL = ifc.STAMP_LABEL.encode()


def torque_stamp_ns(raw: bytes) -> int | None:
    """Return the answered odometry stamp of a serialized ``wheel_torques`` message, or None."""
    i = raw.find(_LABEL)
    if i < 0:
        return None
    j = raw.find(b'\x00', i)
    try:
        return int(raw[i + len(_LABEL):j])
    except ValueError:
        return None


class Probe(GraphProbe):
    """
    An rclpy context + node in the bench process that records raw messages.

    ``watch(topic, type)`` keeps, per message, the middleware receive time
    [ns, system clock], the source (publish) time [ns] and the raw bytes'
    parsed stamp (``parse``).
    """

    def __init__(self, domain_id: int, name: str = 'bench_probe') -> None:
        """Create a private context on ``domain_id`` (localhost discovery)."""
        if not DOMAIN_FIRST <= domain_id <= DOMAIN_LAST:
            msg = f'domain id {domain_id} outside {DOMAIN_FIRST}-{DOMAIN_LAST}'
            raise ValueError(msg)
        super().__init__(domain_id, name, enable_rosout=False, start_parameter_services=False)
        self.records: dict[str, list[tuple[int, int, int | None]]] = {}
        self.subs: dict[str, Any] = {}

    def watch(self, topic: str, msg_type: Any,
              parse: Callable[[bytes], int | None] | None = None) -> list[Any]:
        """Record (received ns, source ns, parsed stamp) of each message on ``topic``."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        box: list[tuple[int, int, int | None]] = self.records.setdefault(topic, [])

        def cb(raw: bytes, info: Any) -> None:
            box.append((int(info['received_timestamp']), int(info['source_timestamp']),
                        parse(raw) if parse is not None else None))

        qos = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
        self.subs[topic] = self.node.create_subscription(msg_type, topic, cb, qos, raw=True)
        return box

    BATCH_S = 0.01   # [s] the messages are taken in batches this far apart

    def pump(self) -> None:
        """
        Take every queued message of the watched topics, without an executor.

        The executor's wait set (rclpy's SingleThreadedExecutor: the subscriptions and
        their QoS events, attached and detached on every wait) cost the probe about 1 ms
        of CPU per message: at 4 robots (800 messages/s) its Python thread used 0.9 of a
        core, CPU the robots under test need. Each subscription is instead emptied with
        ``take_message`` every ``BATCH_S``; the arrival times are the middleware's
        (message info), so the batching does not change them (depth 100000).
        """
        for sub in self.subs.values():
            with sub.handle:
                while True:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                    if got is None:
                        break
                    sub.callback(*got)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` [s] of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(min(self.BATCH_S, max(0.0, end - time.monotonic())))
            self.pump()

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``cond()`` or ``timeout`` [s]; whether it became true."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            time.sleep(self.BATCH_S)
            self.pump()
            if cond():
                return True
        return bool(cond())

    def drain(self, seconds: float = 0.5) -> None:
        """Take the messages still queued (spin until nothing new came for ``seconds``)."""
        last = -1
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            n = sum(len(v) for v in self.records.values())
            if n == last:
                return
            last = n
            self.spin_for(seconds)


def pct(values: Sequence[float] | np.ndarray, q: float) -> float:
    """Return the ``q``-th percentile (NaN for no values)."""
    a = np.asarray(values, dtype=float)
    return float(np.percentile(a, q)) if a.size else float('nan')


def loop_stats(odom: Sequence[tuple[int, int, int | None]],
               cmds: Sequence[tuple[int, int, int | None]], dt: float,
               window: tuple[int, int]) -> dict[str, Any]:
    """
    Rate held and latency of one control loop over ``window`` (receive times, ns).

    - missed fraction: 1 - commands received / control periods in the window;
    - late fraction: gaps between consecutive commands longer than 1.5 dt;
    - latency: command arrival minus the header stamp of the odometry it
      answers (the robot stamps it just before publishing), p50/p99/max [ms];
      split into odometry transport (odom arrival - stamp) and the rest.
    """
    t0, t1 = window
    periods = (t1 - t0) / (dt * NS_PER_S)
    c = [r for r in cmds if t0 <= r[0] < t1]
    o = [r for r in odom if t0 <= r[0] < t1]
    odom_arrival = {r[2]: r[0] for r in odom if r[2] is not None}
    lat, transport, answer = [], [], []
    answered: set[int] = set()
    for recv, _src, stamp in c:
        if stamp is None:
            continue
        answered.add(stamp)
        lat.append((recv - stamp) / 1e6)
        if stamp in odom_arrival:
            transport.append((odom_arrival[stamp] - stamp) / 1e6)
            answer.append((recv - odom_arrival[stamp]) / 1e6)
    gaps = np.diff(np.array([r[0] for r in c], dtype=np.int64)) / (dt * NS_PER_S)
    odom_in = [r[2] for r in o if r[2] is not None]
    unanswered = sum(1 for s in odom_in if s not in answered)
    return {
        'periods': periods,
        'commands': len(c),
        'odometry': len(o),
        'command_rate_hz': len(c) / ((t1 - t0) / NS_PER_S),
        'odometry_rate_hz': len(o) / ((t1 - t0) / NS_PER_S),
        'missed_fraction': max(0.0, 1.0 - len(c) / periods) if periods > 0 else float('nan'),
        'late_gap_fraction': float(np.mean(gaps > 1.5)) if gaps.size else float('nan'),
        'max_gap_periods': float(gaps.max()) if gaps.size else float('nan'),
        'duplicate_answers': len(c) - len(answered),
        'odometry_unanswered_fraction': unanswered / len(odom_in) if odom_in else float('nan'),
        'latency_ms': {'p50': pct(lat, 50), 'p90': pct(lat, 90), 'p99': pct(lat, 99),
                       'max': float(max(lat)) if lat else float('nan'), 'n': len(lat)},
        'odom_transport_ms': {'p50': pct(transport, 50), 'p99': pct(transport, 99)},
        'odom_arrival_to_command_ms': {'p50': pct(answer, 50), 'p99': pct(answer, 99)},
    }


def load_average() -> list[float]:
    """Return the 1/5/15-minute load averages, rounded."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []
