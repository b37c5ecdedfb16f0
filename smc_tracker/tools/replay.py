"""
``smc-tracker replay``: republish a bag, or re-evaluate a controller on it.

Republish mode (default): the recorded messages are published again, raw
(the recorded CDR bytes, no deserialization), on their topics, in bag order,
with their original relative timing scaled by ``--rate`` (2 = twice as
fast). ``--topics`` selects topics (relative names match namespaced ones as
in ``analyze``); ``--loop`` starts over at the end until Ctrl-C;
``--clock`` also publishes ``/clock`` (rosgraph_msgs/Clock, best effort) with
the recorded bag time of each message, so nodes with ``use_sim_time`` follow
the replay (a ``/clock`` recorded in the bag is then not republished).
``--wait-for-subscribers S`` waits up to S seconds until every publisher has
a subscriber before the first message. QoS: the recorded offered profiles
when the bag has them (transient local / best effort kept), else reliable,
depth 10 (transient local for ``reference_path`` and ``reference_finished``).
Needs rclpy; the domain is the environment's ``ROS_DOMAIN_ID``.

Re-evaluation mode (``--reevaluate``, no rclpy): the recorded odometry and
reference (the recorded ``active_trajectory`` evaluated at each odometry stamp
when the bag has one, else the point stream interpolated at each odometry
stamp, :mod:`smc_tracker.tools.bagio`; printed) are fed through
``core.controllers.control`` offline (one step per odometry sample; see
:func:`smc_tracker.tools.bagio.recompute_commands`) with the controller of
``--config`` and/or ``--controller`` / ``--law``; the result is compared with
what the bag recorded (``controller_state`` when present: torques, u, s; else
the command topic's torques). Printed per signal: max and RMS difference and
the first time [s from the run start] the difference exceeds ``--tolerance``.
Without ``--config`` the control period ``dt`` (which scales the velocity
limits) is the median odometry step of the bag, unless ``--dt`` is given.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import math
import os
import time
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.errors import BadBagError, BadInputError
from smc_tracker.tools import bagio, options

__all__ = ['add_arguments', 'main', 'reevaluate', 'format_reevaluation', 'republish',
           'message_class']

TRANSIENT_TOPICS = ('reference_path', 'reference_finished')
SPIN_MARGIN = 0.0005  # [s] sleep until this close to a deadline, then spin-wait
# the option groups of smc_tracker.tools.options this command has
SHARED = ('controller', 'topics')


def add_arguments(parser: argparse.ArgumentParser, shared: bool = True) -> None:
    """Options of ``smc-tracker replay`` (``shared``: with the groups of :data:`SHARED` too)."""
    if shared:
        options.add_groups(parser, SHARED)
    parser.add_argument('bag', metavar='BAG', help='bag directory or .mcap/.db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default 1.0)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='republish only these topics (default: all)')
    parser.add_argument('--loop', action='store_true', help='start over at the end')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock with the recorded time')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on every topic')
    parser.add_argument('--reevaluate', action='store_true',
                        help='feed odometry and reference through the controller offline and '
                             'compare its commands with the recorded ones (no DDS)')
    parser.add_argument('--config', metavar='FILE', help='YAML config of the controller')
    parser.add_argument('--dt', type=float, help='control period [s] (default: bag odometry)')
    parser.add_argument('--tolerance', type=float, default=1e-6,
                        help='difference reported as "over tolerance" (default 1e-6)')
    parser.add_argument('--json', metavar='OUT.json', help='write the re-evaluation as JSON')


# ---------------------------------------------------------------- re-evaluation

def _params(args: argparse.Namespace, run: bagio.RunData) -> ControllerParams:
    if args.config:
        prm = options.load_config(args.config).controller
    else:
        prm = ControllerParams()
        steps = np.diff(run.odom_t)
        steps = steps[steps > 0]
        if args.dt is None and len(steps):
            from smc_tracker.tools.analyze import _with_bag_period
            prm = _with_bag_period(prm, float(np.median(steps)), run.path)
    kw: dict[str, Any] = {}
    if args.controller:
        kw['controller'] = args.controller
    if args.law:
        kw['law'] = args.law
    if args.dt is not None:
        kw['dt'] = args.dt
    try:
        return prm.with_(**kw) if kw else prm
    except ValueError as exc:  # ControllerParams refuses the --dt
        msg = f'--dt: {exc}'
        raise BadInputError(msg) from None


def reevaluate(run: bagio.RunData, params: ControllerParams,
               tolerance: float = 1e-6) -> dict[str, Any]:
    """
    Compare recorded commands with those ``params`` computes from the recorded inputs.

    Returns ``{'compared_with': topic, 'steps': n, 'signals': {name: {max_abs,
    rms, first_over_tolerance_s, n_over_tolerance}}}``; times are seconds from
    the run start.
    """
    rc = bagio.recompute_commands(run, params)
    t = rc['t']
    out: dict[str, Any] = {'controller': params.controller, 'law': params.law,
                           'dt': params.dt, 'tolerance': tolerance, 'signals': {}}
    pairs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    if run.has_state and 't' in run.state_fields:
        st = run.state_field('t')
        order = np.argsort(st, kind='stable')
        j = np.searchsorted(st[order], t - bagio.STAMP_MATCH_TOL, side='left')
        j = np.minimum(j, len(st) - 1)
        ok = np.abs(st[order][j] - t) <= bagio.STAMP_MATCH_TOL
        rows = order[j[ok]]
        for name in ('tau_r', 'tau_l', 'vdot', 'wdot', 'u1', 'u2', 's1', 's2'):
            if name in run.state_fields:
                pairs[name] = (t[ok], run.state_field(name)[rows], rc[name][ok])
        out['compared_with'] = run.state_topic
    elif run.command_topic and run.command_type == bagio.ARRAY_TYPE and len(run.command):
        # commands carry no stamp: the i-th command answers the i-th control step
        n = min(len(run.command), len(t))
        pairs['tau_r'] = (t[:n], run.command[:n, 0], rc['tau_r'][:n])
        pairs['tau_l'] = (t[:n], run.command[:n, 1], rc['tau_l'][:n])
        out['compared_with'] = run.command_topic
    else:
        msg = (f'bag {run.path!r} has neither controller_state nor torque commands to compare '
               f'with (topics: {", ".join(sorted(run.topics))})')
        raise BadBagError(msg)
    steps = 0
    for name, (tt, rec, new) in pairs.items():
        d = np.abs(new - rec)
        d = np.where(np.isfinite(d), d, np.inf)
        over = np.flatnonzero(d > tolerance)
        steps = len(d)
        out['signals'][name] = {
            'max_abs': float(np.max(d)) if len(d) else 0.0,
            'rms': float(np.sqrt(np.mean(d * d))) if len(d) else 0.0,
            'first_over_tolerance_s': float(tt[over[0]] - run.t0) if len(over) else None,
            'n_over_tolerance': int(len(over)),
        }
    out['steps'] = steps
    return out


def format_reevaluation(rep: dict[str, Any]) -> str:
    """Text table of :func:`reevaluate`."""
    lines = [f're-evaluated controller={rep["controller"]} law={rep["law"]} dt={rep["dt"]:g} s '
             f'against {rep["compared_with"]} ({rep["steps"]} steps, tolerance '
             f'{rep["tolerance"]:g})',
             f'{"signal":<8} {"max |diff|":>12} {"rms diff":>12} {"first over tol [s]":>19} '
             f'{"steps over":>10}']
    for name, s in rep['signals'].items():
        first = 'never' if s['first_over_tolerance_s'] is None \
            else f'{s["first_over_tolerance_s"]:.4f}'
        lines.append(f'{name:<8} {s["max_abs"]:>12.4g} {s["rms"]:>12.4g} {first:>19} '
                     f'{s["n_over_tolerance"]:>10d}')
    return '\n'.join(lines)


# ---------------------------------------------------------------- republish

def message_class(msgtype: str) -> Any:
    """Python class of ``pkg/msg/Type`` from the installed ROS interfaces."""
    parts = msgtype.split('/')
    if len(parts) != 3:
        msg = f'message type {msgtype!r} is not of the form pkg/msg/Type'
        raise BadBagError(msg)
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        msg = f'message type {msgtype!r} is not installed (cannot import {parts[0]}.{parts[1]})'
        raise BadBagError(msg) from None


def _qos(conn: Any) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    profiles = list(getattr(conn.ext, 'offered_qos_profiles', []) or [])
    transient = any(getattr(p.durability, 'name', '') == 'TRANSIENT_LOCAL' for p in profiles)
    best_effort = bool(profiles) and all(
        getattr(p.reliability, 'name', '') == 'BEST_EFFORT' for p in profiles)
    name = conn.topic.rsplit('/', 1)[-1]
    if not profiles:
        transient = name in TRANSIENT_TOPICS
        best_effort = conn.topic == '/clock'
    return QoSProfile(
        depth=max(10, max((p.depth for p in profiles), default=10)),
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def _sleep_until(deadline: float) -> None:
    while True:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        if left > SPIN_MARGIN:
            time.sleep(left - SPIN_MARGIN)


def republish(bag: str, rate: float = 1.0, topics: Sequence[str] | None = None,
              loop: bool = False, clock: bool = False, wait_for_subscribers: float = 0.0,
              log: Any = print) -> dict[str, int]:
    """Publish the bag's messages with their recorded timing; returns counts per topic."""
    if not (math.isfinite(rate) and rate > 0.0):
        msg = f'--rate must be a finite number > 0, got {rate!r}'
        raise BadInputError(msg)
    if not (math.isfinite(wait_for_subscribers) and wait_for_subscribers >= 0.0):
        msg = f'--wait-for-subscribers must be >= 0 [s], got {wait_for_subscribers!r}'
        raise BadInputError(msg)
    reader = bagio.open_reader(bag)
    try:
        all_topics = [c.topic for c in reader.connections]
        if topics:
            chosen = []
            for name in topics:
                t = bagio.match_topic(name, all_topics)
                if t is None:
                    msg = (f'--topics: bag {bag!r} has no topic {name!r}; its topics: '
                           f'{", ".join(sorted(set(all_topics)))}')
                    raise BadInputError(msg)
                chosen.append(t)
        else:
            chosen = list(all_topics)
        if clock:
            chosen = [t for t in chosen if t != '/clock']
        conns = [c for c in reader.connections if c.topic in set(chosen)]
        classes = {c.msgtype: message_class(c.msgtype) for c in conns}
        return _publish_loop(reader, conns, classes, rate, loop, clock, wait_for_subscribers,
                             log)
    finally:
        reader.close()


def _publish_loop(reader: Any, conns: list[Any], classes: dict[str, Any], rate: float,
                  loop: bool, clock: bool, wait_s: float, log: Any) -> dict[str, int]:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    counts: dict[str, int] = {}
    try:
        node = rclpy.create_node('smc_tracker_replay', context=ctx)
        pubs: dict[tuple[str, str], Any] = {}
        for c in conns:
            key = (c.topic, c.msgtype)
            if key not in pubs:
                pubs[key] = node.create_publisher(classes[c.msgtype], c.topic, _qos(c))
                counts[c.topic] = 0
        clock_pub = None
        clock_cls: Any = None
        if clock:
            clock_cls = message_class('rosgraph_msgs/msg/Clock')
            clock_pub = node.create_publisher(
                clock_cls, '/clock', QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.BEST_EFFORT))
        if wait_s > 0.0:
            end = time.monotonic() + wait_s
            while time.monotonic() < end and not all(
                    p.get_subscription_count() > 0 for p in pubs.values()):
                time.sleep(0.01)
            missing = [k[0] for k, p in pubs.items() if p.get_subscription_count() == 0]
            if missing:
                log(f'no subscriber after {wait_s:g} s on: {", ".join(missing)}')
        n_total = 0
        gc.disable()  # no collector pause between two deadlines
        while True:
            first_ns: int | None = None
            start = time.monotonic()
            for conn, ns, raw in reader.messages(connections=conns):
                if first_ns is None:
                    first_ns = ns
                _sleep_until(start + (ns - first_ns) * 1e-9 / rate)
                if clock_pub is not None:
                    from builtin_interfaces.msg import Time
                    clock_pub.publish(clock_cls(clock=Time(sec=ns // 1_000_000_000,
                                                           nanosec=ns % 1_000_000_000)))
                pubs[(conn.topic, conn.msgtype)].publish(bytes(raw))
                counts[conn.topic] += 1
                n_total += 1
            if not loop or first_ns is None:
                break
        gc.enable()
        log(f'published {n_total} messages: '
            + ', '.join(f'{t}: {n}' for t, n in sorted(counts.items())))
        time.sleep(0.2)  # let reliable writers deliver the last samples
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return counts


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker replay``; returns the exit code."""
    if args.reevaluate:
        run = bagio.read_run(args.bag, odom=args.odom, reference=args.reference,
                             command=args.command)
        if not (math.isfinite(args.tolerance) and args.tolerance >= 0.0):
            msg = f'--tolerance must be >= 0, got {args.tolerance!r}'
            raise BadInputError(msg)
        print(f'reference: {run.reference_source}')
        rep = reevaluate(run, _params(args, run), args.tolerance)
        rep['reference_source'] = run.reference_source
        print(format_reevaluation(rep))
        if args.json:
            try:
                with open(args.json, 'w', encoding='utf-8') as fh:
                    json.dump(rep, fh, indent=2)
                    fh.write('\n')
            except OSError as exc:
                msg = f'--json: cannot write {args.json!r}: {exc.strerror}'
                raise BadInputError(msg) from None
        return 0
    if 'ROS_DOMAIN_ID' not in os.environ:
        print('note: ROS_DOMAIN_ID is not set; publishing on domain 0')
    republish(args.bag, rate=args.rate, topics=args.topics, loop=args.loop, clock=args.clock,
              wait_for_subscribers=args.wait_for_subscribers)
    return 0
