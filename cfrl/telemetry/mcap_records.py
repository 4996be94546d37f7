"""MCAP record framing for the file walk (:func:`cfrl.telemetry.mcap_scan.scan`).

- :func:`parse_record` parses one record from a slice bounded by its own length field; the
  record must fill that slice exactly, so a damaged record costs that record, never the framing
  of the ones after it.  :func:`chunk_records` expands a chunk (its CRC checked).
- Where the framing itself is lost, :func:`resync` finds the next place reading can resume: an
  intact chunk (a ``0x06`` record whose inner sizes add up and whose uncompressed CRC matches),
  metadata or attachment record, or else the summary start or footer.
- :func:`header_at`, :func:`tail_footer` and :func:`attachment_crc` check the header after a
  damaged opening magic, the footer at the end of the file and an attachment's own CRC.

Offsets are byte offsets into the file.
"""

from __future__ import annotations

import io
import re
import struct
import zlib
from collections.abc import Callable

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream

MAGIC = b"\x89MCAP0\r\n"
PREFIX = 9  # opcode u8 + length u64
FOOTER_LEN = PREFIX + 8 + 8 + 4

PARSERS: dict[int, Callable[[ReadDataStream, int], McapRecord]] = {
    Opcode.HEADER: lambda s, n: Header.read(s),
    Opcode.FOOTER: lambda s, n: Footer.read(s),
    Opcode.SCHEMA: lambda s, n: Schema.read(s),
    Opcode.CHANNEL: lambda s, n: Channel.read(s),
    Opcode.MESSAGE: lambda s, n: Message.read(s, n),
    Opcode.CHUNK: lambda s, n: Chunk.read(s),
    Opcode.MESSAGE_INDEX: lambda s, n: MessageIndex.read(s),
    Opcode.CHUNK_INDEX: lambda s, n: ChunkIndex.read(s),
    Opcode.ATTACHMENT: lambda s, n: Attachment.read(s),
    Opcode.ATTACHMENT_INDEX: lambda s, n: AttachmentIndex.read(s),
    Opcode.STATISTICS: lambda s, n: Statistics.read(s),
    Opcode.METADATA: lambda s, n: Metadata.read(s),
    Opcode.METADATA_INDEX: lambda s, n: MetadataIndex.read(s),
    Opcode.SUMMARY_OFFSET: lambda s, n: SummaryOffset.read(s),
    Opcode.DATA_END: lambda s, n: DataEnd.read(s),
}
RECORD_NAMES = {op: Opcode(op).name.title().replace("_", "") for op in PARSERS}

# Everything a damaged record body can raise while being parsed or decompressed.
PARSE_ERRORS = (Exception,)


class _Short(Exception):
    """A record body that does not fill its length field exactly."""


class _StrictStream(ReadDataStream):
    """mcap's stream returns short reads at the end of a buffer; a record must not."""

    def read(self, length: int) -> bytes:
        out = super().read(length)
        if len(out) != length:
            raise _Short(f"wanted {length} bytes, {len(out)} left")
        return out


def parse_record(op: int, body: bytes) -> McapRecord:
    """The record of opcode ``op`` from ``body``, the bytes its length field bounds; raises when
    the body does not parse or does not fill them exactly."""
    stream = _StrictStream(io.BytesIO(body))
    rec = PARSERS[op](stream, len(body))
    if stream.count != len(body):
        raise _Short(f"{stream.count} of {len(body)} bytes")
    return rec


def chunk_records(rec: Chunk) -> list[tuple[int, McapRecord | None]]:
    """(offset inside the uncompressed data, record) for each record of a chunk; CRC checked."""
    raw, size = get_chunk_data_stream(rec, validate_crc=True)
    if size != rec.uncompressed_size:
        raise _Short(f"uncompressed size {size} != {rec.uncompressed_size}")
    stream = _StrictStream(io.BytesIO(raw.read(size)))
    out: list[tuple[int, McapRecord | None]] = []
    while stream.count < size:
        off = stream.count
        op, n = stream.read1(), stream.read8()
        body = stream.read(n)
        out.append((off, parse_record(op, body) if op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)
                    else None))
    return out


def chunk_at(data: bytes, q: int) -> int | None:
    """Length of an intact chunk record starting at ``q`` (derived from its inner sizes, not
    its possibly damaged length field), or None."""
    if q + PREFIX + 40 > len(data):
        return None
    b = q + PREFIX
    crc, clen = struct.unpack_from("<II", data, b + 24)
    if crc == 0 or clen not in (0, 3, 4) or data[b + 32:b + 32 + clen] not in (b"", b"lz4", b"zstd"):
        return None
    (rlen,) = struct.unpack_from("<Q", data, b + 32 + clen)
    length = 32 + clen + 8 + rlen
    if b + length > len(data):
        return None
    try:
        rec = parse_record(Opcode.CHUNK, data[b:b + length])
        chunk_records(rec)  # type: ignore[arg-type]
    except PARSE_ERRORS:
        return None
    return length


def _framed_at(data: bytes, q: int) -> int | None:
    """Length of a metadata or attachment record at ``q`` that fills its length field exactly
    (an attachment must also pass its CRC), or None."""
    if q + PREFIX > len(data):
        return None
    (length,) = struct.unpack_from("<Q", data, q + 1)
    if q + PREFIX + length > len(data):
        return None
    try:
        rec = parse_record(data[q], data[q + PREFIX:q + PREFIX + length])
    except PARSE_ERRORS:
        return None
    if isinstance(rec, Attachment):
        stored, computed = attachment_crc(data[q + PREFIX:q + PREFIX + length])
        if stored == 0 or stored != computed:
            return None
    return length


_CANDIDATES = re.compile(b"[\\x06\\x09\\x0c]")


def resync(data: bytes, start: int, extra: list[int]) -> tuple[int, int | None] | None:
    """The next place at or after ``start`` where reading can resume: an intact chunk, metadata
    or attachment record (with its length), or else the first of the ``extra`` positions after
    ``start`` (summary start, footer) with its length read from the file."""
    limit = min([e for e in extra if e > start], default=len(data))
    for m in _CANDIDATES.finditer(data, start, limit):
        q = m.start()
        length = chunk_at(data, q) if data[q] == Opcode.CHUNK else _framed_at(data, q)
        if length is not None:
            return q, length
    return (limit, None) if limit < len(data) else None


def header_at(data: bytes) -> bool:
    """True when an intact header record follows the (damaged) opening magic."""
    if len(data) < 8 + PREFIX or data[8] != Opcode.HEADER:
        return False
    (length,) = struct.unpack_from("<Q", data, 9)
    try:
        parse_record(Opcode.HEADER, data[8 + PREFIX:8 + PREFIX + length])
    except PARSE_ERRORS:
        return False
    return True


def tail_footer(data: bytes) -> tuple[int, Footer] | None:
    """(position, record) of the footer just before the closing magic at the end of ``data``,
    or None."""
    if len(data) < 8 + FOOTER_LEN + 8 or data[-8:] != MAGIC:
        return None
    pos = len(data) - 8 - FOOTER_LEN
    if data[pos] != Opcode.FOOTER or struct.unpack_from("<Q", data, pos + 1)[0] != 20:
        return None
    return pos, parse_record(Opcode.FOOTER, data[pos + PREFIX:pos + FOOTER_LEN])  # type: ignore[return-value]


def attachment_crc(body: bytes) -> tuple[int, int]:
    """(stored, computed) CRC of an attachment record body: the spec's CRC covers every field
    before it (times, name, media type, data)."""
    return struct.unpack_from("<I", body, len(body) - 4)[0], zlib.crc32(body[:-4])
