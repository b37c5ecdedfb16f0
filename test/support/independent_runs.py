"""
Closed-loop runs of the package's reference_publisher + smc_controller with the independent robot.

Shared by ``test/ros/test_independent_robot.py`` and the measurements of issue 11
(``python test/support/independent_runs.py --help``). The robot
(``test/support/independent_unicycle.py``) runs as its own process at 50 Hz; the
controller runs in cmd_vel mode; a probe records the odometry, the commands,
``controller_state`` and ``active_trajectory``. The tracking error is
computed here from the odometry and the trajectory the controller says it
tracks (``active_trajectory``: points and start stamp), independently of the
controller's own ``controller_state``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable, Sequence

from independent_unicycle import start_process
import numpy as np
from ros_helpers import (claim_domain, CONFIG, ros_env, start_node, stop_node, TestGraph,
                         wait_for)

HERE = Path(__file__).resolve().parent

CONTROLLER = 'smc_tracker.ros.controller_node'
REFERENCE = 'smc_tracker.ros.reference_node'
NS = 1_000_000_000
LOCKSTEP_DT = 0.02   # [s] lockstep: one step = one 50 Hz odometry period


@dataclass
class RunResult:
    """What one run recorded (times [s] on the odometry clock)."""

    odom_t: np.ndarray                      # [s] odometry stamps
    odom: np.ndarray                        # (N, 5) x, y, theta, v, w
    cmd_t: np.ndarray                       # [s] probe receipt (system clock) of commands
    cmd: np.ndarray                         # (M, 2) v, w commanded
    cmd_stamp: np.ndarray                   # [s] odometry stamp each command answers (stamped)
    states: list[dict[str, float]]          # controller_state rows
    start_ns: int | None                    # start of the active trajectory [ns]
    traj: Any = None                        # SampledTrajectory tracked
    point_stamps: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [s] reference
    point_origin_ns: int | None = None      # [ns] stamp - time_from_start of the stream
    outputs: list[str] = field(default_factory=list)

    def pairing_lag(self) -> np.ndarray:
        """Age [s] of the newest streamed point at each odometry stamp (latest pairing)."""
        r = np.sort(self.point_stamps)
        i = np.searchsorted(r, self.odom_t, side='right') - 1
        ok = i >= 0
        return self.odom_t[ok] - r[i[ok]]

    def position_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (t from the start [s], |p - p_ref| [m]) at every odometry stamp."""
        assert self.start_ns is not None and self.traj is not None
        t = self.odom_t - self.start_ns / NS
        keep = t >= 0.0
        ref = np.array([[r.x, r.y] for r in (self.traj.sample(float(s)) for s in t[keep])])
        err = np.hypot(self.odom[keep, 0] - ref[:, 0], self.odom[keep, 1] - ref[:, 1])
        return t[keep], err


def run_graph(domain: int, ref_params: dict[str, Any], ctl_params: dict[str, Any],
              run_time: float, stamped: bool = True,
              initial: tuple[float, float, float] = (2.0, 0.0, math.pi / 2),
              order: Sequence[str] = ('controller', 'reference', 'robot'),
              gap: float = 0.0, log_dir: Path | None = None,
              repo: Path | None = None,
              actions: Sequence[tuple[float, Callable[[Any], None]]] = (),
              from_active: bool = False, latched_states: bool = False,
              lockstep: int = 0, until: Callable[[Any], bool] | None = None) -> RunResult:
    """
    Start the nodes in ``order`` (``gap`` [s] apart), record ``run_time`` [s], stop.

    ``lockstep`` > 0: the run is on simulated time, ``lockstep`` steps of
    ``LOCKSTEP_DT`` (the controller's and the reference's period, the robot's
    odometry period as in the real-time runs: the robot publishes /clock and
    steps once the command answering its odometry arrived); it ends after that
    many answered steps, whatever the wall time (``run_time`` unused), and each
    action runs once the probe has heard an odometry stamped at or after its
    time (simulated [s]; at 0: before the controller's first step, which waits
    for a trajectory).

    ``order`` names 'controller', 'reference' and 'robot' (leave one out to
    play it from the probe); ``actions`` are (time [s] after the first
    odometry, function of the probe) run during the recording; ``repo`` runs
    the nodes of another checkout (a baseline); default this one.
    ``from_active``: ``run_time`` and the actions count from the controller's first
    ``active_trajectory`` (tracking started) instead of the first odometry.
    ``latched_states``: the controller keeps its last 1000 ``controller_state`` rows
    for a late reader (a transient-local override) and the probe reads them so, so
    the rows before the probe matched are heard too. ``until`` (a function of
    the probe): after ``run_time``, the recording goes on until it holds (a
    time-out of 60 s only detects a hang).
    """
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from smc_tracker.wire import decode
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ctl = {'output_mode': 'cmd_vel', 'cmd_vel_type': 'stamped' if stamped else 'unstamped',
           **ctl_params}
    if latched_states:
        ctl.update({'qos_overrides./controller_state.publisher.durability': 'transient_local',
                    'qos_overrides./controller_state.publisher.depth': 1000})
    ref = {'trajectory': 'circle', **ref_params}
    readers = 1 + sum(name != 'robot' for name in order)   # odom: the probe and the nodes
    if lockstep:
        sim = {'lockstep': True, 'use_sim_time': True, 'dt': LOCKSTEP_DT}
        # the first command waits for the robot's reader and the probe's two
        ctl.update(sim, lockstep_command_subscribers=3, lockstep_state_subscribers=1)
        ref.update(sim)
    procs: dict[str, Any] = {}
    logs = log_dir or Path('/tmp')
    env = ros_env(domain)
    if repo is not None:
        env['PYTHONPATH'] = str(repo) + os.pathsep + env['PYTHONPATH']

    def start(name: str) -> None:
        log = str(logs / f'{name}-{domain}.log')
        if name == 'robot':
            procs[name] = start_process(env, stamped=stamped, initial=initial, log_path=log,
                                        rate=1.0 / LOCKSTEP_DT if lockstep else 50.0,
                                        lockstep=bool(lockstep), subscribers=readers,
                                        steps=lockstep)
        else:
            module, params = (CONTROLLER, ctl) if name == 'controller' else (REFERENCE, ref)
            procs[name] = _start(module, domain, params, log, env, repo or HERE.parent)

    with TestGraph(domain) as g:
        odom = g.subscribe('odom', Odometry)
        cmds = g.subscribe('cmd_vel', TwistStamped if stamped else Twist)
        cmd_rx: list[float] = []
        g.node.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel',
                                   lambda _m: cmd_rx.append(time.time()), 100)
        states = g.subscribe('controller_state', Float64MultiArray,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
                             if latched_states else None)
        active = g.subscribe('active_trajectory', MultiDOFJointTrajectory, latched)
        points = g.subscribe('reference', MultiDOFJointTrajectory)
        try:
            for i, name in enumerate(order):
                if i:
                    g.spin_for(gap)
                start(name)
            # the run starts when the robot publishes
            assert wait_for(lambda: len(odom) > 0, 60.0, g.spin_once), 'no odometry'
            if lockstep:   # ... and ends with the command answering the last step
                pending = sorted(actions, key=lambda a: a[0])

                def done() -> bool:
                    while pending and _stamp(odom[-1]) >= pending[0][0] * NS:
                        pending.pop(0)[1](g)
                    return (not pending and len({_stamp(m) for m in odom}) > lockstep
                            and len(cmds) >= lockstep)
                assert wait_for(done, 60.0 + 0.1 * lockstep, g.spin_once), \
                    f'lockstep stalled: {len(odom)} odometry, {len(cmds)} commands'
                g.spin_for(0.2)   # anything after the end would show up here
                actions, run_time = (), 0.0
            if from_active:   # ... or, asked for, when the controller starts tracking
                assert wait_for(lambda: len(active) > 0, 60.0, g.spin_once), 'no tracking'
            t0 = time.monotonic()
            for at, act in sorted(actions, key=lambda a: a[0]):
                g.spin_for(max(0.0, at - (time.monotonic() - t0)))
                act(g)
            g.spin_for(max(0.0, run_time - (time.monotonic() - t0)))
            if until is not None:
                assert wait_for(lambda: until(g), 60.0, g.spin_once), 'run: until never held'
        finally:
            outs = []
            for name in ('robot', 'reference', 'controller'):
                p = procs.get(name)
                if p is not None:
                    stop_node(p)
        for name in ('controller', 'reference', 'robot'):
            path = logs / f'{name}-{domain}.log'
            outs.append(path.read_text() if path.exists() else '')
        if lockstep:   # a resent odometry repeats a stamp: keep the first of each
            seen: set[int] = set()
            odom = [m for m in odom if not (_stamp(m) in seen or seen.add(_stamp(m)))]
        o = [decode.odom_to_state(m) for m in odom]
        start_ns = traj = None
        if active:
            start_ns, _frame, traj = decode.msg_to_trajectory(active[-1])
        cmd_v = np.array([decode.twist_to_velocity(m) for m in cmds]).reshape(-1, 2)
        cmd_stamp = np.array([decode.time_to_ns(m.header.stamp) / NS for m in cmds]) if stamped \
            else np.zeros(len(cmds))
        return RunResult(np.array([s / NS for s, _ in o]), np.array([st for _, st in o]),
                         np.array(cmd_rx), cmd_v, cmd_stamp,
                         [decode.controller_state_from_msg(m) for m in states], start_ns, traj,
                         np.array([decode.time_to_ns(m.header.stamp) / NS for m in points]),
                         (decode.time_to_ns(points[0].header.stamp)
                          - decode.duration_to_ns(points[0].points[0].time_from_start))
                         if points else None, outs)


def heard_tracking(g: Any) -> bool:
    """Say whether the probe ``g`` heard a tracking row (status 0) of ``controller_state``."""
    from smc_tracker import interface as ifc
    i = ifc.CONTROLLER_STATE_FIELDS.index('status')
    return any(m.data[i] == 0.0 for m in g.messages.get('controller_state', ()))


def heard_tracking_and_points(g: Any) -> bool:
    """Say whether ``g`` heard a tracking row and a streamed ``reference`` point."""
    return heard_tracking(g) and bool(g.messages.get('reference', ()))


def _stamp(msg: Any) -> int:
    """Header stamp [ns] of a message."""
    return int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)


def _start(module: str, domain: int, params: dict[str, Any], log: str, env: dict,
           repo: Path) -> Any:
    """Start a node of this checkout as every test does (start_node), or of another one."""
    if repo == HERE.parent:
        return start_node(module, CONFIG, domain, extra_params=params, log_path=log)
    import subprocess
    from ros_helpers import _param_arg
    args = ['--ros-args', '--params-file', str(repo / 'config' / 'smc_tracker.yaml')]
    for k, v in params.items():
        args += ['-p', _param_arg(k, v)]
    cmd = [sys.executable, '-m', module, *args]   # another checkout: its own interpreter
    out = open(log, 'w')  # noqa: SIM115 (closed with the child)
    return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                            cwd=str(repo), start_new_session=True)


def _claimed_run(job: tuple[tuple[Any, ...], dict[str, Any]]) -> RunResult:
    args, kwargs = job
    with claim_domain() as d:
        return run_graph(d, *args, **kwargs)


def run_graphs(jobs: Sequence[tuple[tuple[Any, ...], dict[str, Any]]]) -> list[RunResult]:
    """
    Run several :func:`run_graph` (``(args, kwargs)`` after the domain) at the same time.

    Each runs in its own process (spawned: a fresh rclpy) on a domain of its own
    (:func:`claim_domain`), so the graphs do not hear each other; the results come
    back in the order of ``jobs``. A graph here needs little CPU (a 50 Hz robot,
    a controller answering it, a 100 Hz reference stream): six at once take
    about the time of one; what they share is the CPU's latency, which moves a
    tracking error, so only tests that measure none run this way.
    ``actions`` must be picklable (module-level functions).
    """
    import concurrent.futures
    import multiprocessing
    ctx = multiprocessing.get_context('spawn')
    with concurrent.futures.ProcessPoolExecutor(len(jobs), mp_context=ctx) as pool:
        return list(pool.map(_claimed_run, jobs))


def circle_rms(res: RunResult, duration: float) -> float:
    """RMS position error [m] over the second half of a circle of ``duration`` [s]."""
    t, err = res.position_error()
    half = (t >= 0.5 * duration) & (t <= duration)
    return float(np.sqrt(np.mean(err[half] ** 2)))


def paired_offsets(res: RunResult, speed: float, t_from: float, t_to: float) -> np.ndarray:
    """
    Time offset [s] of the reference the controller used, against the odometry stamp.

    The reference the controller paired with an odometry message is the
    robot's pose plus the posture error (xe, ye) of its ``controller_state``
    row; on the circle (radius 2 m, centre 0) its angle gives its time.
    """
    od = {round(float(s), 6): st for s, st in zip(res.odom_t, res.odom)}
    assert res.start_ns is not None
    out = []
    for r in res.states:
        tt = r['t'] - res.start_ns / NS
        st = od.get(round(r['t'], 6))
        if r['status'] != 0.0 or not (t_from <= tt <= t_to) or st is None:
            continue
        x, y, th = st[0], st[1], st[2]
        xr = x + math.cos(th) * r['xe'] - math.sin(th) * r['ye']
        yr = y + math.sin(th) * r['xe'] + math.cos(th) * r['ye']
        tau = math.atan2(yr, xr) * 2.0 / speed
        out.append(math.remainder(tau - tt, 4.0 * math.pi / speed))
    return np.array(out)


def main(argv: Sequence[str] | None = None) -> int:
    """Measure repeated 20 s circle runs (issue 11); print one JSON line per run."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument('--speed', type=float, default=1.0, help='circle speed [m/s]')
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--unstamped', action='store_true')
    ap.add_argument('--ctl', action='append', default=[],
                    help='controller parameter name=value (value in JSON)')
    ap.add_argument('--repo', type=Path, default=None,
                    help='run the nodes of this checkout (e.g. an older commit)')
    a = ap.parse_args(argv)
    from smc_tracker.core.references import Circle
    from smc_tracker.core.trajectory import from_reference
    duration = 20.0
    ctl = {k: json.loads(v) for k, v in (s.split('=', 1) for s in a.ctl)}
    for i in range(a.runs):
        with claim_domain() as d:
            res = run_graph(d, {'circle.speed': a.speed, 'circle.duration': duration}, ctl,
                            duration + 3.0, stamped=not a.unstamped, repo=a.repo)
        if res.traj is None or ctl.get('reference_input') == 'points':
            # no active_trajectory (old nodes, points input): the stream's own time origin
            res.traj = from_reference(Circle(speed=a.speed, duration=duration), duration,
                                      0.05)
            res.start_ns = res.point_origin_ns
        t, err = res.position_error()
        half = (t >= 0.5 * duration) & (t <= duration)
        offs = paired_offsets(res, a.speed, 0.5 * duration, duration)
        n = min(len(res.cmd_t), len(res.cmd_stamp))
        lat = res.cmd_t[:n] - res.cmd_stamp[:n] if not a.unstamped else np.zeros(0)
        print(json.dumps({
            'run': i, 'speed_m_s': a.speed, 'ctl': ctl, 'repo': str(a.repo or ''),
            'rms_second_half_mm': 1e3 * float(np.sqrt(np.mean(err[half] ** 2))),
            'max_second_half_mm': 1e3 * float(err[half].max()),
            'paired_reference_offset_ms_mean': 1e3 * float(offs.mean()),
            'paired_reference_offset_ms_sd': 1e3 * float(offs.std()),
            'command_latency_ms_p50_p99': ([1e3 * float(np.percentile(lat, q)) for q in (50, 99)]
                                           if len(lat) else None),
            'odometry_period_ms': 1e3 * float(np.median(np.diff(res.odom_t)))}), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
