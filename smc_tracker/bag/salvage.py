"""
Salvage of a damaged bag: a sequential scan of its storage file that keeps what is readable.

A sqlite3 file is read as the pages it holds (its header's page count set to
them); an MCAP file by its records in file order
(:mod:`smc_tracker.bag.mcap_scan`). What a scan recovers (:class:`Salvage`)
also words the error of a bag that cannot be read whole
(:func:`damage_report`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from smc_tracker.bag.access import storage_of
from smc_tracker.bag.mcap_scan import MCAP_MAGIC, scan_mcap

__all__ = ['Salvage', 'salvage', 'damage_report']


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
    out = Salvage()
    data = path.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        out.error = 'not an MCAP file'
        return out
    scan_mcap(data, out)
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


def damage_report(path: str, p: Path, why: str, declared: dict[str, int] | None = None) -> str:
    """
    Word the BadBagError of bag ``path`` (storage ``p``) that failed to read for ``why``.

    The text says what a salvage of it recovers, where the scan stopped, the
    message counts the bag declares, and that ``--salvage`` reads the rest.
    """
    sv = salvage(p)
    stop = f' (the scan stopped: {sv.error})' if sv.error else ''
    decl = ''
    if declared:
        decl = '; the bag declares ' + ', '.join(f'{t}: {n}' for t, n in sorted(declared.items()))
    return (f'bag {path!r} ({storage_of(p)}) is truncated or corrupt: {why}; '
            f'what could be read: {sv.summary()}{stop}{decl}; '
            '--salvage analyzes the readable part')
