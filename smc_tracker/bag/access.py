"""
Opening a rosbag2 bag with ``rosbags``: its storage file, its types, its topics by name.

A bag is a directory (with ``metadata.yaml``) or a single ``.mcap`` /
``.db3`` file; the storage format (MCAP or sqlite3) is detected by
``rosbags``. A bag directory whose ``metadata.yaml`` is missing (a recorder
that was killed) is opened through its single storage file. Message types
come from the bag itself (the message definitions stored per connection);
the Jazzy type store is the fallback for types a bag does not define. Topic
names given relative (``odom``) also match a bag's ``/odom`` or a namespaced
``/robot1/odom`` when exactly one topic ends that way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from smc_tracker.errors import BadBagError

__all__ = ['storage_of', 'resolve', 'open_reader', 'make_typestore', 'bag_topics',
           'match_topic', 'describe_topics', 'metadata_counts']


def storage_of(path: Path) -> str:
    """Storage format of a bag path: 'mcap', 'sqlite3', the metadata's, or 'unknown'."""
    if path.is_file():
        return {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(path.suffix, path.suffix)
    meta = path / 'metadata.yaml'
    if meta.exists():
        for line in meta.read_text(errors='replace').splitlines():
            if 'storage_identifier' in line:
                return line.split(':', 1)[1].strip()
    return 'unknown'


def resolve(path: str | Path) -> Path:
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
    p = resolve(path)
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, OSError, sqlite3 errors...
        msg = (f'cannot open bag {str(path)!r} ({storage_of(p)}): {exc}; '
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


def describe_topics(topics: dict[str, str], counts: dict[str, int] | None = None) -> str:
    """List topics with their types (and message counts when known), for error texts."""
    if not topics:
        return 'no topics'
    items = []
    for t in sorted(topics):
        c = f', {counts[t]} msgs' if counts and t in counts else ''
        items.append(f'{t} ({topics[t]}{c})')
    return ', '.join(items)


def metadata_counts(p: Path) -> dict[str, int]:
    """Topic -> message count that metadata.yaml declares (empty when unreadable)."""
    meta = (p if p.is_dir() else p.parent) / 'metadata.yaml'
    try:
        import yaml
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        return {t['topic_metadata']['name']: int(t['message_count'])
                for t in info['topics_with_message_count']}
    except Exception:  # noqa: B902 - no or broken metadata
        return {}
