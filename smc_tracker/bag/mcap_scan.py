"""
The MCAP record parser of a salvage: a sequential scan of the records up to the first damage.

Schema (0x03), channel (0x04) and message (0x05) records are read in file
order, chunks (0x06) decompressed and scanned in turn; the footer (0x02) or
data end (0x0F) record ends the scan. A record cut off ends it with the cut
named; of an uncompressed chunk cut off, its whole records before the cut
are kept.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from smc_tracker.bag.salvage import Salvage

__all__ = ['MCAP_MAGIC', 'scan_mcap']

MCAP_MAGIC = b'\x89MCAP0\r\n'


def scan_mcap(data: bytes, out: Salvage) -> None:
    """
    Add the schemas, channels and messages of the MCAP file ``data`` to ``out``.

    The scan starts after the magic; whatever stops it (a cut, a damaged
    record, a chunk that does not decompress) is ``out.error``.
    """
    from rosbags.rosbag2.storage_mcap import decompress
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
