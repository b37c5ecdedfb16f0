"""
Reading rosbag2 bags of this package's topics into numpy arrays (no rclpy).

Bags are read with ``rosbags``: a bag directory (with ``metadata.yaml``), or
a single ``.mcap`` / ``.db3`` file; the storage format (MCAP or sqlite3) is
detected by ``rosbags``. A bag directory whose ``metadata.yaml`` is missing
(a recorder that was killed) is opened through its single storage file.

Message types come from the bag itself (the message definitions stored per
connection); the Jazzy type store is the fallback for types a bag does not
define. Messages are streamed: only the numbers the analysis needs are kept.

Topic names given relative (``odom``) also match a bag's ``/odom`` or a
namespaced ``/robot1/odom`` when exactly one topic ends that way.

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
``reference`` gives the tracking error the controller computed. Both carry
the one start of the run (``docs/interfaces.md``, "One start"): the
trajectory's header stamp, the points' stamp minus their
``time_from_start``; ``RunData.t0`` is that start.
``RunData.reference_source`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
import sys
from typing import Any, Iterator, NotRequired, Sequence, TypedDict

import numpy as np

from smc_tracker.core.controllers import (
    advance_memory, Command, control, ControllerParams, initial_memory)
from smc_tracker.core.metrics import Metrics, metrics_of_run
from smc_tracker.core.model import posture_error, quat_to_yaw
from smc_tracker.core.ops import NUMPY
from smc_tracker.core.records import RunRecord
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import interpolate, SampledTrajectory
from smc_tracker.errors import BadBagError, BadInputError
from smc_tracker.interface import (ARRAY_TYPE, COMMAND_TOPICS, CONTROLLER_STATE_FIELDS,
                                   ODOM_TYPE, STAMP_LABEL, STATUS_WAITING,
                                   TRAJECTORY_TYPE as REFERENCE_TYPE, TWIST_STAMPED_TYPE,
                                   TWIST_TYPE)
from smc_tracker.wire import decode

__all__ = ['RunData', 'read_run', 'metrics_from_run', 'aligned_series', 'AlignedSeries',
           'recompute_commands', 'as_sim_run', 'trim_run',
           'match_topic', 'open_reader', 'bag_topics', 'make_typestore', 'salvage', 'Salvage',
           'CONTROLLER_STATE_FIELDS', 'COMMAND_TOPICS']

STAMP_MATCH_TOL = 1e-6  # [s] a controller_state row belongs to the odometry of this stamp
STREAM_GAP = 0.5        # [s] streamed points further apart than this are not interpolated


@dataclass
class RunData:
    """
    The numbers of one recorded run, as arrays (times in seconds).

    ``odom_t`` (N,) header stamps; ``odom_pose`` (N, 3) x [m], y [m], yaw [rad];
    ``odom_twist`` (N, 2) v [m/s], w [rad/s]. ``ref_t`` (M,) reference times;
    ``ref_pose`` (M, 3); ``ref_vel`` (M, 2) v_r, w_r; ``ref_accel`` (M, 2)
    dv_r/dt, dw_r/dt; ``ref_time_from_start`` (M,). ``state`` (K, F) rows of
    ``controller_state`` with column names ``state_fields``; ``command_t`` (C,)
    and ``command`` (C, 2): [tau_R, tau_L] [N m] (Float64MultiArray) or
    [v, w] [m/s, rad/s] (Twist). ``t0`` is the run start (the first
    reference stamp minus its time_from_start, else the first odometry stamp).
    """

    path: str
    storage: str
    topics: dict[str, str]                      # every topic of the bag -> type
    counts: dict[str, int]                      # messages read per topic
    odom_topic: str
    reference_topic: str
    state_topic: str | None = None
    command_topic: str | None = None
    command_type: str | None = None
    odom_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    odom_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    odom_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ref_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ref_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ref_vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ref_accel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ref_time_from_start: np.ndarray = field(default_factory=lambda: np.zeros(0))
    state_fields: tuple[str, ...] = ()
    state: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    command_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    command: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    command_stamped: bool = False   # command_t are odometry stamps, not receive times
    t0: float = 0.0
    reference_source: str = ''      # what the reference rows are (see the module text)

    def state_field(self, name: str) -> np.ndarray:
        """Column ``name`` of the controller_state rows."""
        if name not in self.state_fields:
            msg = (f'controller_state field {name!r} not in the bag '
                   f'(fields: {", ".join(self.state_fields) or "none"})')
            raise BadBagError(msg)
        return self.state[:, self.state_fields.index(name)]

    @property
    def has_state(self) -> bool:
        """Say whether the bag holds controller_state rows."""
        return self.state_topic is not None and len(self.state) > 0


# ---------------------------------------------------------------- bag access

def _storage_of(path: Path) -> str:
    if path.is_file():
        return {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(path.suffix, path.suffix)
    meta = path / 'metadata.yaml'
    if meta.exists():
        for line in meta.read_text(errors='replace').splitlines():
            if 'storage_identifier' in line:
                return line.split(':', 1)[1].strip()
    return 'unknown'


def _resolve(path: str | Path) -> Path:
    """Return the path rosbags should open: the directory, or its single storage file."""
    p = Path(path)
    if not p.exists():
        msg = f'bag {str(p)!r} does not exist'
        raise BadBagError(msg)
    if p.is_dir() and not (p / 'metadata.yaml').exists():
        files = sorted(p.glob('*.mcap')) + sorted(p.glob('*.db3'))
        if len(files) == 1:
            return files[0]
        msg = (f'bag {str(p)!r} has no metadata.yaml and '
               f'{len(files)} storage files (.mcap/.db3); expected exactly one')
        raise BadBagError(msg)
    return p


def open_reader(path: str | Path) -> Any:
    """Open a bag with rosbags; any failure becomes a BadBagError naming the bag."""
    from rosbags.rosbag2 import Reader
    p = _resolve(path)
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, OSError, sqlite3 errors...
        msg = (f'cannot open bag {str(path)!r} ({_storage_of(p)}): {exc}; '
               'nothing could be read (the file is truncated or corrupt?)')
        raise BadBagError(msg) from None
    return reader


def make_typestore(connections: Sequence[Any]) -> Any:
    """Jazzy type store plus the types defined in the bag's connections (the bag wins)."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
    base = get_typestore(Stores.ROS2_JAZZY)
    typs: dict[str, Any] = dict(base.fielddefs)
    for conn in connections:
        fmt = getattr(conn.msgdef.format, 'name', '')
        data = conn.msgdef.data
        if not data:
            continue
        try:
            if fmt == 'MSG':
                typs.update(get_types_from_msg(data, conn.msgtype))
            elif fmt == 'IDL':
                sep = '=' * 80 + '\n'
                parts = data.split(sep)[1:] if data.startswith(sep + 'IDL: ') else [data]
                for part in parts:
                    idl = part.split('\n', 1)[1] if part.startswith('IDL: ') else part
                    typs.update(get_types_from_idl(idl))
        except Exception:  # an unparsable definition: keep the Jazzy one  # noqa: B902
            continue
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store


def bag_topics(reader: Any) -> dict[str, str]:
    """Topic -> message type of every connection of an open reader."""
    return {c.topic: c.msgtype for c in reader.connections}


def match_topic(name: str, topics: Sequence[str]) -> str | None:
    """
    Return the bag topic that ``name`` designates, or None.

    An exact name (leading slash optional) wins; a relative name also matches
    one topic ending in ``/name`` (a namespaced recording). Several such
    topics are ambiguous: BadBagError listing them.
    """
    want = name.strip()
    norm = {t.lstrip('/'): t for t in topics}
    if want.lstrip('/') in norm:
        return norm[want.lstrip('/')]
    if want.startswith('/'):
        return None
    cands = sorted(t for t in topics if t.endswith('/' + want))
    if len(cands) == 1:
        return cands[0]
    if len(cands) > 1:
        msg = f'topic {name!r} is ambiguous in this bag: {", ".join(cands)}; give the full name'
        raise BadBagError(msg)
    return None


def _describe_topics(topics: dict[str, str], counts: dict[str, int] | None = None) -> str:
    if not topics:
        return 'no topics'
    items = []
    for t in sorted(topics):
        c = f', {counts[t]} msgs' if counts and t in counts else ''
        items.append(f'{t} ({topics[t]}{c})')
    return ', '.join(items)


class Progress:
    """A one-line progress bar on stderr (only when enabled)."""

    def __init__(self, label: str, total: int, enabled: bool) -> None:
        """Bar for ``total`` messages; silent unless ``enabled``."""
        self.label, self.total, self.enabled = label, max(int(total), 1), enabled
        self.n, self._shown = 0, -1
        # on a terminal the bar is redrawn in place every 1 %; in a log, a line every 10 %
        self._tty = sys.stderr.isatty()
        self._step = 1 if self._tty else 10
        self._next = 0  # message count of the next redraw

    def update(self, n: int = 1) -> None:
        """Count ``n`` more messages."""
        self.n += n
        if not self.enabled or self.n < self._next:
            return
        pct = min(100, 100 * self.n // self.total)
        pct -= pct % self._step
        self._next = (pct + self._step) * self.total // 100
        if pct != self._shown:
            self._shown = pct
            bar = '#' * (pct // 4)
            line = f'{self.label}: [{bar:<25}] {pct:3d}% ({self.n}/{self.total})'
            sys.stderr.write(f'\r{line}' if self._tty else f'{line}\n')
            sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled and self._shown >= 0 and self._tty:
            sys.stderr.write('\n')
            sys.stderr.flush()


def _progress_enabled(progress: bool | None, total: int) -> bool:
    if progress is not None:
        return progress
    return total >= 20000 and sys.stderr.isatty()


# ---------------------------------------------------------------- salvage

@dataclass
class Salvage:
    """
    What a sequential scan of a damaged storage file recovers.

    ``topics`` topic -> type; ``defs`` type -> (format 'MSG'/'IDL', text);
    ``messages`` (topic, type, bag time [ns], raw CDR) in file order, up to
    ``error`` (why the scan stopped; '' when it reached the end).
    """

    topics: dict[str, str] = field(default_factory=dict)
    defs: dict[str, tuple[str, str]] = field(default_factory=dict)
    messages: list[tuple[str, str, int, bytes]] = field(default_factory=list)
    error: str = ''

    def summary(self) -> str:
        """Say what was recovered: per-topic counts and the bag-time span."""
        if not self.messages:
            return 'no message could be read' + (
                f' (topics found: {", ".join(sorted(self.topics))})' if self.topics else '')
        counts: dict[str, int] = {}
        for topic, _, _, _ in self.messages:
            counts[topic] = counts.get(topic, 0) + 1
        t = [m[2] for m in self.messages]
        got = ', '.join(f'{k}: {counts.get(k, 0)}' for k in sorted(self.topics))
        return (f'{len(self.messages)} messages could be read ({got}), bag time '
                f'{1e-9 * min(t):.3f}..{1e-9 * max(t):.3f} s')


def _salvage_sqlite(path: Path) -> Salvage:
    import sqlite3
    import tempfile
    out = Salvage()
    data = path.read_bytes()
    if len(data) < 100 or not data.startswith(b'SQLite format 3\x00'):
        out.error = 'not an sqlite3 database'
        return out
    page = int.from_bytes(data[16:18], 'big') or 65536
    npages = len(data) // page
    buf = bytearray(data[:npages * page])
    buf[28:32] = npages.to_bytes(4, 'big')   # in-header page count = what is there
    buf[18:20] = b'\x01\x01'                 # read a WAL database as a plain one
    with tempfile.TemporaryDirectory() as tmp:
        fixed = Path(tmp) / 'salvage.db3'
        fixed.write_bytes(bytes(buf))
        con = sqlite3.connect(f'file:{fixed}?mode=ro', uri=True)
        try:
            names = {}
            for tid, name, typ in con.execute('SELECT id, name, type FROM topics'):
                names[tid] = (name, typ)
                out.topics[name] = typ
            try:
                for typ, enc, text in con.execute(
                        'SELECT topic_type, encoding, encoded_message_definition '
                        'FROM message_definitions'):
                    out.defs[typ] = ('IDL' if enc == 'ros2idl' else 'MSG', text)
            except sqlite3.DatabaseError:
                pass
            for tid, ns, raw in con.execute('SELECT topic_id, timestamp, data FROM messages'):
                if tid in names:
                    out.messages.append((*names[tid], int(ns), bytes(raw)))
        except sqlite3.DatabaseError as exc:
            out.error = str(exc)
        finally:
            con.close()
    return out


def _salvage_mcap(path: Path) -> Salvage:
    import struct
    from rosbags.rosbag2.storage_mcap import decompress
    out = Salvage()
    data = path.read_bytes()
    if not data.startswith(b'\x89MCAP0\r\n'):
        out.error = 'not an MCAP file'
        return out
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}

    def string(buf: bytes, pos: int) -> tuple[str, int]:
        (n,) = struct.unpack_from('<I', buf, pos)
        if pos + 4 + n > len(buf):
            raise struct.error('string runs past the record')
        return buf[pos + 4:pos + 4 + n].decode(), pos + 4 + n

    def partial_chunk(body: bytes) -> None:
        # an uncompressed chunk cut off: its records up to the cut are still whole
        comp, p = string(body, 28)
        if comp == '':
            try:
                records(body[p + 8:], 0, True)
            except struct.error:
                pass

    def records(buf: bytes, pos: int, nested: bool) -> None:
        while pos < len(buf):
            if pos + 9 > len(buf):
                raise struct.error('record header cut off')
            op = buf[pos]
            (size,) = struct.unpack_from('<Q', buf, pos + 1)
            body = buf[pos + 9:pos + 9 + size]
            if len(body) < size:
                if op == 0x06 and not nested and len(body) > 40:
                    partial_chunk(body)
                raise struct.error(f'record (opcode 0x{op:02x}) cut off at byte {pos}')
            pos += 9 + size
            if op == 0x03:
                (sid,) = struct.unpack_from('<H', body, 0)
                name, p = string(body, 2)
                enc, p = string(body, p)
                text, _ = string(body, p)
                schemas[sid] = name
                out.defs[name] = ('IDL' if enc == 'ros2idl' else 'MSG', text)
            elif op == 0x04:
                cid, sid = struct.unpack_from('<HH', body, 0)
                topic, _ = string(body, 4)
                typ = schemas.get(sid, '')
                channels[cid] = (topic, typ)
                out.topics[topic] = typ
            elif op == 0x05:
                cid, _, log_time, _ = struct.unpack_from('<HIQQ', body, 0)
                if cid in channels:
                    out.messages.append((*channels[cid], log_time, bytes(body[22:])))
            elif op == 0x06 and not nested:
                _, _, usize, crc = struct.unpack_from('<QQQI', body, 0)
                comp, p = string(body, 28)
                (csize,) = struct.unpack_from('<Q', body, p)
                raw = decompress(bytes(body[p + 8:p + 8 + csize]), comp, usize, crc)
                records(raw, 0, True)
            elif op in (0x02, 0x0F) and not nested:   # footer, data end
                return

    try:
        records(data, 8, False)
    except Exception as exc:  # noqa: B902 - any damage ends the scan
        out.error = str(exc) or type(exc).__name__
    return out


def salvage(path: str | Path) -> Salvage:
    """Scan a damaged bag's storage file sequentially and keep what is readable."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob('*.mcap')) + sorted(p.glob('*.db3'))
        if len(files) != 1:
            return Salvage(error=f'{len(files)} storage files')
        p = files[0]
    try:
        if p.suffix == '.mcap':
            return _salvage_mcap(p)
        if p.suffix == '.db3':
            return _salvage_sqlite(p)
    except OSError as exc:
        return Salvage(error=str(exc))
    return Salvage(error=f'unknown storage {p.suffix!r}')


# ---------------------------------------------------------------- read_run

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


def _broken(path: str, p: Path, why: str, declared: dict[str, int] | None = None) -> str:
    sv = salvage(p)
    stop = f' (the scan stopped: {sv.error})' if sv.error else ''
    decl = ''
    if declared:
        decl = '; the bag declares ' + ', '.join(f'{t}: {n}' for t, n in sorted(declared.items()))
    return (f'bag {path!r} ({_storage_of(p)}) is truncated or corrupt: {why}; '
            f'what could be read: {sv.summary()}{stop}{decl}; '
            '--salvage analyzes the readable part')


def _metadata_counts(p: Path) -> dict[str, int]:
    """Topic -> message count that metadata.yaml declares (empty when unreadable)."""
    meta = (p if p.is_dir() else p.parent) / 'metadata.yaml'
    try:
        import yaml
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        return {t['topic_metadata']['name']: int(t['message_count'])
                for t in info['topics_with_message_count']}
    except Exception:  # noqa: B902 - no or broken metadata
        return {}


def read_run(bag_path: str | Path, odom: str = 'odom', reference: str = 'reference',
             command: str | None = None, state: str | None = 'controller_state',
             progress: bool | None = None, allow_salvage: bool = False,
             trajectory: str | None = 'active_trajectory') -> RunData:
    """
    Read one run from a bag into :class:`RunData`.

    ``odom``, ``reference``, ``command``, ``state``: topic names (see
    :func:`match_topic`). ``command=None`` takes the first of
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
    p = _resolve(bag_path)
    from rosbags.rosbag2 import Reader
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # noqa: B902 - ReaderError, OSError, sqlite3 errors...
        why = f'cannot open it ({exc})'
        if allow_salvage:
            return _read_run(_SalvageSource(salvage(p)), path, p, odom, reference, command,
                             state, progress, trajectory)
        raise BadBagError(_broken(path, p, why, _metadata_counts(p))) from None
    try:
        src = _ReaderSource(reader)
        try:
            return _read_run(src, path, p, odom, reference, command, state, progress,
                             trajectory)
        except _BrokenBag as exc:
            if allow_salvage:
                return _read_run(_SalvageSource(salvage(p)), path, p, odom, reference,
                                 command, state, progress, trajectory)
            msg = _broken(path, p, f'reading failed part-way ({exc})', src.declared)
            raise BadBagError(msg) from None
    finally:
        try:
            reader.close()
        except Exception:  # noqa: B902 - closing a broken bag: the read's own outcome wins
            pass


def _by_stamp(a: np.ndarray) -> np.ndarray:
    """
    Rows in stamp order (column 0), one per stamp; ``a`` itself when they already are.

    Of rows with the same stamp the first received is kept: in lockstep the
    robot resends an odometry message no command answered (``lockstep_resend``)
    and the reference publisher answers it again, so a start held for a while
    leaves the same stamp several times in the bag.
    """
    if len(a) < 2:
        return a
    if not bool(np.all(a[1:, 0] >= a[:-1, 0])):
        a = a[np.argsort(a[:, 0], kind='stable')]
    new = a[1:, 0] != a[:-1, 0]
    if bool(np.all(new)):
        return a
    return a[np.concatenate(([True], new))]


def _read_run(src: Any, path: str, bag: Path, odom: str, reference: str, command: str | None,
              state: str | None, progress: bool | None,
              trajectory: str | None = 'active_trajectory') -> RunData:
    topics = src.topics
    names = list(topics)
    declared = src.declared
    odom_topic = match_topic(odom, names)
    if odom_topic is None:
        msg = (f'bag {path!r} has no odometry topic {odom!r} (use --odom); '
               f'its topics: {_describe_topics(topics, declared)}')
        raise BadBagError(msg)
    traj_topic = match_topic(trajectory, names) if trajectory else None
    if traj_topic is not None and (topics[traj_topic] != REFERENCE_TYPE
                                   or not declared.get(traj_topic, 1)):
        traj_topic = None
    ref_topic = match_topic(reference, names)
    if ref_topic is None and traj_topic is None:
        msg = (f'bag {path!r} has no reference topic {reference!r} (use --reference) and no '
               f'{trajectory!r}; its topics: {_describe_topics(topics, declared)}')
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
                   f'its topics: {_describe_topics(topics, declared)}')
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
    bar = Progress(f'reading {path}', total, _progress_enabled(progress, total))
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
                pt = msg.points[0]
                if not pt.transforms:
                    continue
                tr = pt.transforms[0]
                q = tr.rotation
                vel = pt.velocities[0] if len(pt.velocities) else None
                acc = pt.accelerations[0] if len(pt.accelerations) else None
                ref_rows.append((
                    _stamp(msg.header), tr.translation.x, tr.translation.y,
                    quat_to_yaw(q.x, q.y, q.z, q.w),
                    vel.linear.x if vel else 0.0, vel.angular.z if vel else 0.0,
                    acc.linear.x if acc else 0.0, acc.angular.z if acc else 0.0,
                    _dur(pt.time_from_start)))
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
               f'its topics: {_describe_topics(topics, declared)}')
        raise BadBagError(msg)
    oa = _by_stamp(odom_rows.array())
    if trajs:
        ra = _trajectory_rows(trajs, oa[:, 0])
        source = (f'{traj_topic} ({len(trajs)} trajectory message(s), evaluated at each '
                  'odometry stamp)')
        used_ref = traj_topic
    else:
        if not ref_rows:
            msg = (f'bag {path!r}: reference topic {ref_topic!r} holds no usable messages; '
                   f'its topics: {_describe_topics(topics, declared)}')
            raise BadBagError(msg)
        ra = _stream_rows(_by_stamp(ref_rows.array()), oa[:, 0])
        source = f'{ref_topic} (point stream, interpolated at each odometry stamp)'
        used_ref = ref_topic
    if len(ra) == 0:
        msg = (f'bag {path!r}: no odometry sample after the start of the recorded '
               f'trajectory on {traj_topic!r}')
        raise BadBagError(msg)
    del odom_rows, ref_rows
    run = RunData(path=path, storage=_storage_of(bag), topics=topics, counts=counts,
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


def _trajectory_rows(trajs: list[tuple[float, SampledTrajectory]],
                     odom_t: np.ndarray) -> np.ndarray:
    """
    Return reference rows (stamp, pose, velocities, accelerations, t from start) at odom_t.

    Each odometry stamp takes the trajectory that started last at or before
    it (a re-plan replaces the previous one from its start); stamps before
    the first start have no reference.
    """
    trajs = sorted(trajs, key=lambda st: st[0])
    starts = np.array([st for st, _ in trajs])
    rows = []
    for s in odom_t:
        i = int(np.searchsorted(starts, s + 1e-9, side='right')) - 1
        if i < 0:
            continue
        start, traj = trajs[i]
        r = traj.sample(float(s - start))
        rows.append((s, r.x, r.y, r.theta, r.v, r.w, r.a, r.alpha, s - start))
    return np.array(rows).reshape(-1, 9)


def _row_ref(row: np.ndarray, t: float) -> Reference:
    return Reference(t, *map(float, row[1:8]))


def _stream_rows(ra: np.ndarray, odom_t: np.ndarray) -> np.ndarray:
    """
    Return the streamed reference rows at the odometry stamps ``odom_t`` (plus the last point).

    A stamp equal to a point's (1 ns) takes that point; a stamp between two
    points the reference interpolated between them in the stamps' time axis
    (:func:`~smc_tracker.core.trajectory.interpolate`, the controller's
    ``points`` input); between points further apart than :data:`STREAM_GAP`,
    or of different starts (their ``time_from_start`` does not advance with
    the stamp: the start moved), the earlier point's arc. Stamps before the
    first point have no row; after the last one the last point holds (the
    latest at or before, as :func:`aligned_series` looks it up).
    """
    if len(ra) < 2 or len(odom_t) == 0:
        return ra
    st = ra[:, 0]
    tol = 1e-9
    rows = []
    idx = np.searchsorted(st, odom_t + tol, side='right') - 1
    for s, i in zip(odom_t.tolist(), idx.tolist()):
        if i < 0 or i >= len(ra) - 1:
            continue   # before the first point; after the last one, the last point
        p, q = ra[i], ra[i + 1]
        if s - p[0] <= tol:
            rows.append(p)
            continue
        h = float(q[0] - p[0])
        rp = _row_ref(p, float(p[8]))
        if h > STREAM_GAP or abs((q[8] - p[8]) - h) > 1e-6:
            r = interpolate(rp, rp._replace(t=rp.t + 1.0), rp.t + (s - p[0]), 'arc')
        else:
            r = interpolate(rp, _row_ref(q, rp.t + h), rp.t + (s - p[0]))
        rows.append(np.array((s, r.x, r.y, r.theta, r.v, r.w, r.a, r.alpha, r.t)))
    rows.append(ra[-1])
    return _by_stamp(np.array(rows).reshape(-1, 9))


# ---------------------------------------------------------------- alignment & metrics

def _latest_at_or_before(times: np.ndarray, query: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Index of the last ``times`` <= each query (+tol); -1 when none."""
    return np.searchsorted(times, query + tol, side='right') - 1


def _reference_at_odom(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """(odom indices that have a reference, the reference index of each)."""
    ri = _latest_at_or_before(run.ref_t, run.odom_t)
    keep = np.flatnonzero(ri >= 0)
    return keep, ri[keep]


def recompute_commands(run: RunData, params: ControllerParams | None = None,
                       idx: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """
    Feed the recorded odometry and reference through ``core.controllers.control``.

    One control step per odometry sample that has a reference (the one with
    the same stamp, or the latest before it: the point stream is interpolated at
    the odometry stamps when the bag is read); the aim-point memory advances
    by the stamp difference to the next sample. Returns the
    :class:`~smc_tracker.core.controllers.Command` fields as arrays plus
    ``t`` [s] (odometry stamps) and ``odom_index``.
    """
    prm = params or ControllerParams()
    keep, ri = _reference_at_odom(run)
    if idx is not None:
        sel = np.isin(keep, idx)
        keep, ri = keep[sel], ri[sel]
    table = np.empty((len(keep), len(Command._fields)))  # one row per step, not lists
    mem: Any = None
    last_cmd: Command | None = None
    t_prev = math.nan
    for row, (k, r) in enumerate(zip(keep.tolist(), ri.tolist())):
        x, y, th = run.odom_pose[k]
        v, w = run.odom_twist[k]
        ref = Reference(float(run.ref_t[r]), *map(float, run.ref_pose[r]),
                        *map(float, run.ref_vel[r]), *map(float, run.ref_accel[r]))
        tk = float(run.odom_t[k])
        if mem is None:
            mem = initial_memory(ref, prm)
        elif last_cmd is not None:
            mem = advance_memory(mem, last_cmd, tk - t_prev)
        cmd = control((float(x), float(y), float(th), float(v), float(w)), ref, mem, prm)
        table[row] = cmd
        last_cmd, t_prev = cmd, tk
    res = {k: table[:, j] for j, k in enumerate(Command._fields)}
    res['t'] = run.odom_t[keep]
    res['odom_index'] = keep
    return res


class AlignedSeries(TypedDict):
    """
    A recorded run per control step (:func:`aligned_series`): arrays (K,), and ``source``.

    ``t`` [s] from the run start; robot x, y [m], theta [rad], v [m/s], w
    [rad/s]; reference xr, yr [m], thr [rad], vr [m/s], wr [rad/s], ar
    [m/s^2], alr [rad/s^2]; errors xe, ye [m], the [rad]; s1 [m/s], s2
    [rad/s], u1 [m/s^2], u2 [rad/s^2]; tau_r, tau_l [N m] when known.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    w: np.ndarray
    xr: np.ndarray
    yr: np.ndarray
    thr: np.ndarray
    vr: np.ndarray
    wr: np.ndarray
    ar: np.ndarray
    alr: np.ndarray
    xe: np.ndarray
    ye: np.ndarray
    the: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    source: str
    tau_r: NotRequired[np.ndarray]
    tau_l: NotRequired[np.ndarray]


def aligned_series(run: RunData, params: ControllerParams | None = None) -> AlignedSeries:
    """
    Per control step: time, robot and reference pose, errors (3), s1, s2, u1, u2.

    Errors come from each odometry sample against the reference with the
    same stamp (or the latest before it; a point stream is interpolated at the
    odometry stamps when the bag is read). When the bag holds
    ``controller_state``, the steps are the odometry samples the controller
    acted on (a row whose ``t`` equals the stamp to 1 us; rows of status 1,
    'waiting for inputs', answer none) and s1, s2, u1, u2 are the recorded
    ones; when no row matches a stamp exactly (another
    clock), each odometry sample takes the latest row at or before it.
    Without ``controller_state`` they are recomputed with
    ``core.controllers.control`` and ``params`` (default ControllerParams()),
    at the odometry samples that a recorded command answered (the i-th
    command answers the i-th sample; all samples when there are no commands).
    ``source`` says which.
    """
    keep, ri = _reference_at_odom(run)
    if len(keep) == 0:
        msg = (f'bag {run.path!r}: no odometry sample at or after the first reference '
               f'(odometry {run.odom_t[0]:.3f}..{run.odom_t[-1]:.3f} s, reference from '
               f'{run.ref_t[0]:.3f} s)')
        raise BadBagError(msg)
    have = run.has_state and all(f in run.state_fields for f in ('t', 's1', 's2', 'u1', 'u2'))
    if have:
        st = run.state_field('t')
        rows = np.arange(len(st))
        if 'status' in run.state_fields:  # a 'waiting for inputs' row answers no odometry
            rows = rows[run.state_field('status') != STATUS_WAITING]
        order = rows[np.argsort(st[rows], kind='stable')]
        st_sorted = st[order]
        si = _latest_at_or_before(st_sorted, run.odom_t[keep], STAMP_MATCH_TOL)
        exact = (si >= 0) & (np.abs(st_sorted[np.maximum(si, 0)] - run.odom_t[keep])
                             <= STAMP_MATCH_TOL)
        sel = exact if exact.any() else si >= 0
        keep, ri, si = keep[sel], ri[sel], order[si[sel]]
        s1, s2 = run.state_field('s1')[si], run.state_field('s2')[si]
        u1, u2 = run.state_field('u1')[si], run.state_field('u2')[si]
        source = 'controller_state' if exact.any() else 'controller_state (latest row)'
    else:
        if 0 < len(run.command) < len(keep):
            # the i-th command answers the i-th control step: steps without one are not steps
            keep, ri = keep[:len(run.command)], ri[:len(run.command)]
        rc = recompute_commands(run, params, keep)
        s1, s2, u1, u2 = rc['s1'], rc['s2'], rc['u1'], rc['u2']
        source = 'recomputed'
    pose, rpose = run.odom_pose[keep], run.ref_pose[ri]
    xe, ye, the = posture_error(NUMPY, pose[:, 0], pose[:, 1], pose[:, 2],
                                rpose[:, 0], rpose[:, 1], rpose[:, 2])
    out: AlignedSeries = {
        't': run.odom_t[keep] - run.t0, 'x': pose[:, 0], 'y': pose[:, 1], 'theta': pose[:, 2],
        'v': run.odom_twist[keep, 0], 'w': run.odom_twist[keep, 1],
        'xr': rpose[:, 0], 'yr': rpose[:, 1], 'thr': rpose[:, 2],
        'vr': run.ref_vel[ri, 0], 'wr': run.ref_vel[ri, 1],
        'ar': run.ref_accel[ri, 0], 'alr': run.ref_accel[ri, 1],
        'xe': np.asarray(xe), 'ye': np.asarray(ye), 'the': np.asarray(the),
        's1': s1, 's2': s2, 'u1': u1, 'u2': u2, 'source': source}
    if have and all(f in run.state_fields for f in ('tau_r', 'tau_l')):
        out['tau_r'], out['tau_l'] = run.state_field('tau_r')[si], run.state_field('tau_l')[si]
    elif not have:
        out['tau_r'], out['tau_l'] = rc['tau_r'], rc['tau_l']
    return out


def as_sim_run(run: RunData, params: ControllerParams | None = None) -> RunRecord:
    """
    Return a recorded run as a :class:`~smc_tracker.core.records.RunRecord` (K rows).

    ``t``, ``state`` (K, 5) and ``ref`` (K, 8) at the aligned control steps
    (:func:`aligned_series`), the signals xe, ye, the, s1, s2, u1, u2 (and
    tau_r, tau_l when known), ``disturbance`` nan (not recorded),
    ``diverged_at`` nan, ``source`` that of s and u.
    """
    s = aligned_series(run, params)
    signals = {'xe': s['xe'], 'ye': s['ye'], 'the': s['the'], 's1': s['s1'], 's2': s['s2'],
               'u1': s['u1'], 'u2': s['u2']}
    if 'tau_r' in s and 'tau_l' in s:
        signals['tau_r'], signals['tau_l'] = s['tau_r'], s['tau_l']
    state = np.column_stack([s['x'], s['y'], s['theta'], s['v'], s['w']])
    ref = np.column_stack([s['t'], s['xr'], s['yr'], s['thr'], s['vr'], s['wr'], s['ar'],
                           s['alr']])
    return RunRecord(s['t'], state, ref, np.full((len(s['t']), 2), math.nan), math.nan,
                     signals, source=s['source'])


def trim_run(run: RunData, duration: float) -> RunData:
    """
    Keep the control steps of the first ``duration`` [s] of a run: stamps in [t0, t0 + duration).

    The half-open interval is that of an offline run of ``duration``
    (``core.simulate``: steps t_k = k dt, k < duration / dt; the state at
    t = duration has no control step). Odometry and reference by stamp,
    controller_state rows by their ``t`` field, commands by their stamp
    when they carry one (else, on a clock of their own, all are kept).
    """
    if not (math.isfinite(duration) and duration > 0.0):
        msg = f'duration must be a finite number > 0 [s], got {duration!r}'
        raise BadInputError(msg)
    end = run.t0 + duration - STAMP_MATCH_TOL
    o, r = run.odom_t < end, run.ref_t < end
    c = run.command_t < end if run.command_stamped else np.ones(len(run.command_t), bool)
    kw: dict[str, Any] = {
        'odom_t': run.odom_t[o], 'odom_pose': run.odom_pose[o], 'odom_twist': run.odom_twist[o],
        'ref_t': run.ref_t[r], 'ref_pose': run.ref_pose[r], 'ref_vel': run.ref_vel[r],
        'ref_accel': run.ref_accel[r], 'ref_time_from_start': run.ref_time_from_start[r],
        'command_t': run.command_t[c], 'command': run.command[c]}
    if run.has_state and 't' in run.state_fields:
        kw['state'] = run.state[run.state_field('t') < end]
    return replace(run, **kw)


def metrics_from_run(run: RunData, params: ControllerParams | None = None) -> Metrics:
    """Metrics (``core.metrics.METRIC_KEYS``) of a recorded run; see :func:`aligned_series`."""
    return metrics_of_run(as_sim_run(run, params), params)
