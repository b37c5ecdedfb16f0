"""
Reading one run of this package's topics from a bag into numpy arrays (no rclpy).

:func:`read_run` opens the bag (:mod:`smc_tracker.bag.access`), decodes its
odometry, reference, ``controller_state`` and command messages and keeps
only the numbers the analysis needs (:class:`~smc_tracker.bag.run_data.RunData`);
messages are streamed, the bag is never held in memory. A bag that is
truncated or corrupt is refused with what a salvage of it recovers, or read
through that salvage (:mod:`smc_tracker.bag.salvage`).

Time base: odometry and reference samples carry their ``header.stamp``
[s]; ``controller_state`` rows their ``t`` field (the stamp of the odometry
the step used); commands without a header the bag's receive time.

Reference: when the bag holds ``active_trajectory`` (the whole trajectories
the controller tracked, each stamped with its start), the reference is that
trajectory evaluated at every odometry stamp (the latest trajectory started
by then, :mod:`smc_tracker.core.trajectory`); else the streamed ``reference``
points interpolated at each odometry stamp between the points around it
(:func:`smc_tracker.core.trajectory.interpolate`, as the controller's
``points`` input does; the point itself when one has the stamp, as in
lockstep), so that a bag of another recorder with only ``odom`` and
``reference`` gives the tracking error the controller computed
(:mod:`smc_tracker.bag.reference`). Both carry the one start of the run
(``docs/interfaces.md``, "One start"): the trajectory's header stamp, the
points' stamp minus their ``time_from_start``; ``RunData.t0`` is that start.
``RunData.reference_source`` says which.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from smc_tracker.bag.access import (bag_topics, describe_topics, make_typestore, match_topic,
                                    metadata_counts, resolve, storage_of)
from smc_tracker.bag.progress import Progress, progress_enabled
from smc_tracker.bag.reference import by_stamp, stream_rows, trajectory_rows
from smc_tracker.bag.run_data import RunData
from smc_tracker.bag.salvage import damage_report, Salvage, salvage
from smc_tracker.core.model import quat_to_yaw
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.errors import BadBagError
from smc_tracker.interface import (ARRAY_TYPE, COMMAND_TOPICS, CONTROLLER_STATE_FIELDS,
                                   ODOM_TYPE, STAMP_LABEL,
                                   TRAJECTORY_TYPE as REFERENCE_TYPE, TWIST_STAMPED_TYPE,
                                   TWIST_TYPE)
from smc_tracker.wire import decode

__all__ = ['read_run']


def _stamp(h: Any) -> float:
    return float(h.stamp.sec) + 1e-9 * float(h.stamp.nanosec)


def _dur(d: Any) -> float:
    return float(d.sec) + 1e-9 * float(d.nanosec)


def _fields_of(msg: Any) -> tuple[str, ...] | None:
    dims = msg.layout.dim
    if dims and dims[0].label:
        return tuple(s.strip() for s in dims[0].label.split(','))
    return None


class _Rows:
    """
    Rows of floats kept in one preallocated numpy block (8 bytes a number).

    A Python list of tuples costs ~25 bytes more per number; the block
    starts at the count the bag declares and doubles when a bag holds more.
    """

    def __init__(self, width: int, capacity: int = 0) -> None:
        """Empty block of ``width`` columns, room for ``capacity`` rows."""
        self.buf = np.empty((max(int(capacity), 16), width))
        self.n = 0

    def append(self, row: Sequence[float]) -> None:
        """Add one row."""
        if self.n == len(self.buf):
            grown = np.empty((2 * len(self.buf), self.buf.shape[1]))
            grown[:self.n] = self.buf
            self.buf = grown
        self.buf[self.n] = row
        self.n += 1

    def __len__(self) -> int:
        """Return the number of rows."""
        return self.n

    def array(self) -> np.ndarray:
        """Return the rows as an (n, width) array of its own (the block when it is full)."""
        return self.buf[:self.n].copy() if self.n < len(self.buf) else self.buf


def _array_stamp(msg: Any) -> float | None:
    """Stamp [s] of a Float64MultiArray command (``stamp_ns:<int>`` layout label), or None."""
    for dim in msg.layout.dim[1:]:
        label = dim.label
        if label.startswith(STAMP_LABEL):
            try:
                return 1e-9 * int(label[len(STAMP_LABEL):])
            except ValueError:
                return None
    return None


class _BrokenBag(Exception):
    """A read failure part-way through a bag."""


class _ReaderSource:
    """Messages of a bag rosbags opened."""

    def __init__(self, reader: Any) -> None:
        self.reader = reader
        self.topics = bag_topics(reader)
        self.declared = {c.topic: c.msgcount for c in reader.connections}
        self.conns = list(reader.connections)
        self.salvaged = False

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        gen = self.reader.messages(connections=conns)
        while True:
            try:
                conn, ns, raw = next(gen)
            except StopIteration:
                return
            except Exception as exc:  # noqa: B902 - storage errors of every kind
                raise _BrokenBag(str(exc) or type(exc).__name__) from None
            yield conn.topic, conn.msgtype, ns, raw


class _SalvageSource:
    """Messages a sequential scan recovered from a damaged bag."""

    def __init__(self, sv: Salvage) -> None:
        from types import SimpleNamespace as NS
        self.sv = sv
        self.topics = dict(sv.topics)
        self.declared: dict[str, int] = {}
        for topic, _, _, _ in sv.messages:
            self.declared[topic] = self.declared.get(topic, 0) + 1
        self.conns = [NS(topic='', msgtype=typ, msgdef=NS(format=NS(name=fmt), data=text))
                      for typ, (fmt, text) in sv.defs.items()]
        self.salvaged = True

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        return (m for m in self.sv.messages if m[0] in topics)


def read_run(bag_path: str | Path, odom: str = 'odom', reference: str = 'reference',
             command: str | None = None, state: str | None = 'controller_state',
             progress: bool | None = None, allow_salvage: bool = False,
             trajectory: str | None = 'active_trajectory') -> RunData:
    """
    Read one run from a bag into :class:`RunData`.

    ``odom``, ``reference``, ``command``, ``state``: topic names (see
    :func:`~smc_tracker.bag.access.match_topic`). ``command=None`` takes the first of
    ``COMMAND_TOPICS`` the bag has; ``state=None`` skips controller_state.
    ``progress``: progress bar on stderr (None: only for long reads on a tty).
    Raises BadBagError when the bag cannot be read, lacks the odometry or
    reference topic (the text lists the bag's topics) or is truncated or
    corrupt (the text says what a sequential scan of it recovers).
    ``allow_salvage`` reads such a bag's recoverable messages instead.
    ``trajectory``: the topic of the tracked trajectories (None: use the
    point stream even when the bag has them).
    """
    path = str(bag_path)
    p = resolve(bag_path)
    from rosbags.rosbag2 import Reader
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # noqa: B902 - ReaderError, OSError, sqlite3 errors...
        why = f'cannot open it ({exc})'
        if allow_salvage:
            return _read_run(_SalvageSource(salvage(p)), path, p, odom, reference, command,
                             state, progress, trajectory)
        raise BadBagError(damage_report(path, p, why, metadata_counts(p))) from None
    try:
        src = _ReaderSource(reader)
        try:
            return _read_run(src, path, p, odom, reference, command, state, progress,
                             trajectory)
        except _BrokenBag as exc:
            if allow_salvage:
                return _read_run(_SalvageSource(salvage(p)), path, p, odom, reference,
                                 command, state, progress, trajectory)
            msg = damage_report(path, p, f'reading failed part-way ({exc})', src.declared)
            raise BadBagError(msg) from None
    finally:
        try:
            reader.close()
        except Exception:  # noqa: B902 - closing a broken bag: the read's own outcome wins
            pass


def _read_run(src: Any, path: str, bag: Path, odom: str, reference: str, command: str | None,
              state: str | None, progress: bool | None,
              trajectory: str | None = 'active_trajectory') -> RunData:
    topics = src.topics
    names = list(topics)
    declared = src.declared
    odom_topic = match_topic(odom, names)
    if odom_topic is None:
        msg = (f'bag {path!r} has no odometry topic {odom!r} (use --odom); '
               f'its topics: {describe_topics(topics, declared)}')
        raise BadBagError(msg)
    traj_topic = match_topic(trajectory, names) if trajectory else None
    if traj_topic is not None and (topics[traj_topic] != REFERENCE_TYPE
                                   or not declared.get(traj_topic, 1)):
        traj_topic = None
    ref_topic = match_topic(reference, names)
    if ref_topic is None and traj_topic is None:
        msg = (f'bag {path!r} has no reference topic {reference!r} (use --reference) and no '
               f'{trajectory!r}; its topics: {describe_topics(topics, declared)}')
        raise BadBagError(msg)
    for topic, want in ((odom_topic, ODOM_TYPE), (ref_topic, REFERENCE_TYPE)):
        if topic is not None and topics[topic] != want:
            msg = f'topic {topic!r} of bag {path!r} has type {topics[topic]}, expected {want}'
            raise BadBagError(msg)
    state_topic = match_topic(state, names) if state else None
    if state_topic is not None and topics[state_topic] != ARRAY_TYPE:
        state_topic = None
    if command:
        cmd_topic = match_topic(command, names)
        if cmd_topic is None:
            msg = (f'bag {path!r} has no command topic {command!r}; '
                   f'its topics: {describe_topics(topics, declared)}')
            raise BadBagError(msg)
    else:
        cmd_topic = next((t for t in (match_topic(c, names) for c in COMMAND_TOPICS)
                          if t is not None), None)
    cmd_type = topics[cmd_topic] if cmd_topic else None
    if cmd_type not in (None, ARRAY_TYPE, TWIST_STAMPED_TYPE, TWIST_TYPE):
        msg = (f'command topic {cmd_topic!r} has type {cmd_type}; expected {ARRAY_TYPE}, '
               f'{TWIST_STAMPED_TYPE} or {TWIST_TYPE}')
        raise BadBagError(msg)

    wanted = {odom_topic} | {t for t in (ref_topic, state_topic, cmd_topic, traj_topic) if t}
    store = make_typestore([c for c in src.conns if c.topic in wanted or not c.topic])
    counts = dict.fromkeys(sorted(wanted), 0)
    # streamed: each message is decoded, its numbers go into a preallocated block, and
    # the message is dropped; the bag is never held in memory
    odom_rows = _Rows(6, declared.get(odom_topic, 0))
    ref_rows = _Rows(9, declared.get(ref_topic, 0) if ref_topic else 0)
    trajs: list[tuple[float, SampledTrajectory]] = []   # (start [s], trajectory)
    state_rows: _Rows | None = None
    cmd_rows = _Rows(3, declared.get(cmd_topic, 0) if cmd_topic else 0)
    cmd_stamped = True  # every array command carried its odometry stamp
    state_fields: tuple[str, ...] | None = None
    skipped = 0
    total = sum(declared.get(t, 0) for t in wanted)
    bar = Progress(f'reading {path}', total, progress_enabled(progress, total))
    try:
        for topic, msgtype, bag_ns, raw in src.messages(wanted):
            try:
                msg = store.deserialize_cdr(raw, msgtype)
            except Exception as exc:  # noqa: B902 - a damaged message
                if src.salvaged:
                    skipped += 1
                    continue
                raise _BrokenBag(f'message {sum(counts.values()) + 1} on {topic} does not '
                                 f'deserialize: {exc}') from None
            if topic == odom_topic:
                p, tw = msg.pose.pose, msg.twist.twist
                q = p.orientation
                odom_rows.append((_stamp(msg.header), p.position.x, p.position.y,
                                  quat_to_yaw(q.x, q.y, q.z, q.w), tw.linear.x, tw.angular.z))
            elif topic == traj_topic:
                tr_ = _trajectory_of(msg)
                if tr_ is not None:
                    trajs.append(tr_)
            elif topic == ref_topic:
                if not msg.points:
                    continue
                r = decode.point_to_reference(msg.points[0])   # the nodes' decoder
                if r is None:
                    continue
                ref_rows.append((_stamp(msg.header), r.x, r.y, r.theta, r.v, r.w, r.a, r.alpha,
                                 r.t))
            elif topic == state_topic:
                f = _fields_of(msg)
                if state_fields is None:
                    state_fields = f or (CONTROLLER_STATE_FIELDS
                                         if len(msg.data) == len(CONTROLLER_STATE_FIELDS)
                                         else tuple(f'f{i}' for i in range(len(msg.data))))
                if len(msg.data) != len(state_fields):
                    continue  # a row of another layout
                if state_rows is None:
                    state_rows = _Rows(len(state_fields), declared.get(state_topic or '', 0))
                state_rows.append(msg.data)
            elif topic == cmd_topic:
                if cmd_type == ARRAY_TYPE:
                    if len(msg.data) < 2:
                        continue
                    st = _array_stamp(msg)
                    cmd_stamped = cmd_stamped and st is not None
                    cmd_rows.append((1e-9 * bag_ns if st is None else st,
                                     float(msg.data[0]), float(msg.data[1])))
                elif cmd_type == TWIST_STAMPED_TYPE:
                    cmd_rows.append((_stamp(msg.header), msg.twist.linear.x,
                                     msg.twist.angular.z))
                else:
                    cmd_rows.append((1e-9 * bag_ns, msg.linear.x, msg.angular.z))
            else:
                continue
            counts[topic] += 1
            bar.update()
    finally:
        bar.close()

    if not odom_rows:
        msg = (f'bag {path!r}: odometry topic {odom_topic!r} holds no messages; '
               f'its topics: {describe_topics(topics, declared)}')
        raise BadBagError(msg)
    oa = by_stamp(odom_rows.array())
    if trajs:
        ra = trajectory_rows(trajs, oa[:, 0])
        source = (f'{traj_topic} ({len(trajs)} trajectory message(s), evaluated at each '
                  'odometry stamp)')
        used_ref = traj_topic
    else:
        if not ref_rows:
            msg = (f'bag {path!r}: reference topic {ref_topic!r} holds no usable messages; '
                   f'its topics: {describe_topics(topics, declared)}')
            raise BadBagError(msg)
        ra = stream_rows(by_stamp(ref_rows.array()), oa[:, 0])
        source = f'{ref_topic} (point stream, interpolated at each odometry stamp)'
        used_ref = ref_topic
    if len(ra) == 0:
        msg = (f'bag {path!r}: no odometry sample after the start of the recorded '
               f'trajectory on {traj_topic!r}')
        raise BadBagError(msg)
    del odom_rows, ref_rows
    run = RunData(path=path, storage=storage_of(bag), topics=topics, counts=counts,
                  odom_topic=odom_topic, reference_topic=str(used_ref),
                  state_topic=state_topic if state_rows is not None else None,
                  command_topic=cmd_topic, command_type=cmd_type,
                  odom_t=oa[:, 0], odom_pose=oa[:, 1:4], odom_twist=oa[:, 4:6],
                  ref_t=ra[:, 0], ref_pose=ra[:, 1:4], ref_vel=ra[:, 4:6],
                  ref_accel=ra[:, 6:8], ref_time_from_start=ra[:, 8])
    if state_rows is not None and len(state_rows) and state_fields:
        run.state_fields = state_fields
        run.state = state_rows.array()
    if len(cmd_rows):
        ca = cmd_rows.array()
        run.command_t, run.command = ca[:, 0], ca[:, 1:3]
        run.command_stamped = cmd_type == TWIST_STAMPED_TYPE or (
            cmd_type == ARRAY_TYPE and cmd_stamped)
    run.t0 = float(ra[0, 0] - ra[0, 8])
    run.reference_source = source
    return run


def _trajectory_of(msg: Any) -> tuple[float, SampledTrajectory] | None:
    """(start [s], trajectory) of a recorded MultiDOFJointTrajectory, or None if unusable."""
    try:   # the nodes' decoder, unchecked: the bag holds what was recorded
        return _stamp(msg.header), SampledTrajectory.from_points(
            decode.trajectory_references(msg, check=False))
    except ValueError:
        return None
