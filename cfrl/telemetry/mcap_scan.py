"""Walk an MCAP file record by record, check it against its own indexes, and say what is damaged.

The reader needs more than mcap's :class:`~mcap.stream_reader.StreamReader` gives:

- Every record is parsed from a slice bounded by its own length field, and must fill that slice
  exactly, so a damaged record costs that record, never the framing of the ones after it.
- Where the framing itself is lost (a flipped length or opcode, a damaged header, a flipped byte
  in the opening magic), the walk resynchronises on the next intact chunk: a ``0x06`` record whose
  inner sizes add up and whose uncompressed CRC matches, so later chunks are recovered.
- Once the whole file is walked, the summary is checked the way an indexed reader relies on it:
  the footer's summary CRC and the data section CRC; each ChunkIndex against the chunk at its
  offset; each MessageIndex entry against the message at that offset inside the chunk before it;
  Statistics, attachment and metadata indexes and summary offsets against what the data holds.
  Foxglove's ``@mcap/core`` reads through the footer, summary and indexes, so a file whose
  index does not match its data is not complete even when every message was recovered.  A file
  written without indexes (the official writer's ``IndexType.NONE``: no ChunkIndex, no
  MessageIndex records) is valid and read by streaming; what it has is checked.
- Bytes after the closing magic (something appended to a whole log) are counted, not taken for
  a missing summary: the log is read whole, but a reader that looks for the footer at the end of
  the file does not find it.

Offsets in the texts are byte offsets into the file.  The result lists the records found, in file
order, with chunks expanded into the schema, channel and message records inside them.
"""

from __future__ import annotations

import io
import re
import struct
import zlib
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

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
_PREFIX = 9  # opcode u8 + length u64
_FOOTER_LEN = _PREFIX + 8 + 8 + 4
_MAX_LISTED = 3  # problems of one kind spelled out; the rest are counted

_PARSERS: dict[int, Callable[[ReadDataStream, int], McapRecord]] = {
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
_NAMES = {op: Opcode(op).name.title().replace("_", "") for op in _PARSERS}

# Everything a damaged record body can raise while being parsed or decompressed.
_PARSE_ERRORS = (Exception,)


class _Short(Exception):
    """A record body that does not fill its length field exactly."""


class _StrictStream(ReadDataStream):
    """mcap's stream returns short reads at the end of a buffer; a record must not."""

    def read(self, length: int) -> bytes:
        out = super().read(length)
        if len(out) != length:
            raise _Short(f"wanted {length} bytes, {len(out)} left")
        return out


@dataclass
class _ChunkInfo:
    pos: int
    length: int
    rec: Chunk
    ok: bool
    messages: dict[int, tuple[int, int]] = field(default_factory=dict)  # offset -> (channel, log_time)
    index_pos: list[int] = field(default_factory=list)  # MessageIndex records after it


@dataclass
class ScanResult:
    """What the walk found.

    ``records``: readable records in file order (chunks expanded).  ``closed``: the footer and
    the closing magic were read.  ``bytes_read``: end of the last record read whole.
    ``corrupt_chunks``: chunks whose data failed its CRC or did not decompress.  ``damage``:
    where the file's framing or records are broken, one sentence each.  ``index_problems``: where
    the summary and indexes disagree with the data.  ``ends_early``: the file stops inside a
    record (a cut copy, a killed writer) rather than being damaged inside.  ``trailing_bytes``:
    bytes after the closing magic (a whole log with something appended; a reader that looks for
    the footer at the end of the file does not find it).
    """

    records: list[McapRecord] = field(default_factory=list)
    closed: bool = False
    bytes_read: int = 0
    corrupt_chunks: int = 0
    damage: list[str] = field(default_factory=list)
    index_problems: list[str] = field(default_factory=list)
    ends_early: bool = False
    skipped_bytes: int = 0
    magic_ok: bool = True
    trailing_bytes: int = 0


def _parse(op: int, body: bytes) -> McapRecord:
    stream = _StrictStream(io.BytesIO(body))
    rec = _PARSERS[op](stream, len(body))
    if stream.count != len(body):
        raise _Short(f"{stream.count} of {len(body)} bytes")
    return rec


def _chunk_records(rec: Chunk) -> list[tuple[int, McapRecord | None]]:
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
        out.append((off, _parse(op, body) if op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)
                    else None))
    return out


def _chunk_at(data: bytes, q: int) -> int | None:
    """Length of an intact chunk record starting at ``q`` (derived from its inner sizes, not
    its possibly damaged length field), or None."""
    if q + _PREFIX + 40 > len(data):
        return None
    b = q + _PREFIX
    crc, clen = struct.unpack_from("<II", data, b + 24)
    if crc == 0 or clen not in (0, 3, 4) or data[b + 32:b + 32 + clen] not in (b"", b"lz4", b"zstd"):
        return None
    (rlen,) = struct.unpack_from("<Q", data, b + 32 + clen)
    length = 32 + clen + 8 + rlen
    if b + length > len(data):
        return None
    try:
        rec = _parse(Opcode.CHUNK, data[b:b + length])
        _chunk_records(rec)  # type: ignore[arg-type]
    except _PARSE_ERRORS:
        return None
    return length


def _framed_at(data: bytes, q: int) -> int | None:
    """Length of a metadata or attachment record at ``q`` that fills its length field exactly
    (an attachment must also pass its CRC), or None."""
    if q + _PREFIX > len(data):
        return None
    (length,) = struct.unpack_from("<Q", data, q + 1)
    if q + _PREFIX + length > len(data):
        return None
    try:
        rec = _parse(data[q], data[q + _PREFIX:q + _PREFIX + length])
    except _PARSE_ERRORS:
        return None
    if isinstance(rec, Attachment):
        stored, computed = _attachment_crc(data[q + _PREFIX:q + _PREFIX + length])
        if stored == 0 or stored != computed:
            return None
    return length


_CANDIDATES = re.compile(b"[\\x06\\x09\\x0c]")


def _resync(data: bytes, start: int, extra: list[int]) -> tuple[int, int | None] | None:
    """The next place at or after ``start`` where reading can resume: an intact chunk, metadata
    or attachment record (with its length), or else the first of the ``extra`` positions after
    ``start`` (summary start, footer) with its length read from the file."""
    limit = min([e for e in extra if e > start], default=len(data))
    for m in _CANDIDATES.finditer(data, start, limit):
        q = m.start()
        length = _chunk_at(data, q) if data[q] == Opcode.CHUNK else _framed_at(data, q)
        if length is not None:
            return q, length
    return (limit, None) if limit < len(data) else None


def _header_at(data: bytes) -> bool:
    """True when an intact header record follows the (damaged) opening magic."""
    if len(data) < 8 + _PREFIX or data[8] != Opcode.HEADER:
        return False
    (length,) = struct.unpack_from("<Q", data, 9)
    try:
        _parse(Opcode.HEADER, data[8 + _PREFIX:8 + _PREFIX + length])
    except _PARSE_ERRORS:
        return False
    return True


def _tail_footer(data: bytes) -> tuple[int, Footer] | None:
    if len(data) < 8 + _FOOTER_LEN + 8 or data[-8:] != MAGIC:
        return None
    pos = len(data) - 8 - _FOOTER_LEN
    if data[pos] != Opcode.FOOTER or struct.unpack_from("<Q", data, pos + 1)[0] != 20:
        return None
    return pos, _parse(Opcode.FOOTER, data[pos + _PREFIX:pos + _FOOTER_LEN])  # type: ignore[return-value]


class _Problems:
    """Collects index problems, spelling out a few of each kind."""

    def __init__(self) -> None:
        self.by_kind: dict[str, list[str]] = defaultdict(list)

    def add(self, kind: str, text: str) -> None:
        self.by_kind[kind].append(text)

    def texts(self) -> list[str]:
        out = []
        for items in self.by_kind.values():
            out += items[:_MAX_LISTED]
            if len(items) > _MAX_LISTED:
                out.append(f"... and {len(items) - _MAX_LISTED} more like it")
        return out


def scan(data: bytes) -> ScanResult:
    """Walk ``data`` (a whole MCAP file) and check it; see the module docstring."""
    res = ScanResult()
    size = len(data)
    tail = _tail_footer(data)
    extra = [] if tail is None else [tail[0]] + ([tail[1].summary_start] if tail[1].summary_start else [])
    positions: dict[int, tuple[int, McapRecord]] = {}  # pos -> (record length incl. prefix, record)
    chunks: dict[int, _ChunkInfo] = {}
    summary: list[tuple[int, int, McapRecord]] = []
    after_chunks: list[tuple[int, int, McapRecord]] = []  # every non-chunk record, for the summary
    in_summary, last_chunk, data_end_pos = False, None, None
    footer: tuple[int, Footer] | None = None
    data_messages: Counter[int] = Counter()
    data_schemas: dict[int, Schema] = {}
    data_channels: dict[int, Channel] = {}
    mi_problems = _Problems()

    # A file that still ends with the closing magic was not cut short: damage inside it is damage.
    sealed = size >= 2 * len(MAGIC) and data[-len(MAGIC):] == MAGIC
    pos = len(MAGIC)
    if data[:len(MAGIC)] != MAGIC:
        res.magic_ok = False
        found = (8, None) if _header_at(data) else _resync(data, 0, extra)
        if found is None:
            return res
        res.damage.append(f"the opening magic bytes are damaged; reading resumed at byte {found[0]:,}")
        res.skipped_bytes += found[0]
        pos, forced = found
    else:
        forced = None
    first = True
    while True:
        if footer is not None:
            if data[pos:pos + 8] == MAGIC and pos + 8 == size:
                res.closed, res.bytes_read = True, size
            elif data[pos:pos + 8] == MAGIC:
                # whole up to its closing magic, then bytes the writer never wrote
                res.closed, res.bytes_read = True, pos + 8
                res.trailing_bytes = size - pos - 8
            else:
                res.damage.append(f"the closing magic bytes after the footer (byte {pos:,}) are damaged")
            break
        if sealed and pos == size - len(MAGIC):
            res.damage.append("the footer is missing or damaged (the file still ends with the closing "
                              "magic bytes)")
            break
        if pos + _PREFIX > size:
            res.ends_early = pos < size
            break
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if forced is not None:
            length, forced = forced, None
        end = pos + _PREFIX + length
        rec: McapRecord | None = None
        problem = ""
        if op not in _PARSERS and end <= size and _chunk_at(data, pos) == length:
            res.damage.append(f"the opcode byte of the chunk at byte {pos:,} is damaged "
                              f"(0x{op:02x}); the chunk itself is intact and was read")
            op = Opcode.CHUNK
        if op not in _PARSERS and op < 0x80:
            problem = f"an unknown record type 0x{op:02x}"
        elif end > size:
            problem = "a record that runs past the end of the file"
        elif op in _PARSERS:
            try:
                rec = _parse(op, data[pos + _PREFIX:end])
            except _PARSE_ERRORS:
                problem = f"an unreadable {_NAMES[op]} record"
        if first and not problem and op != Opcode.HEADER and res.magic_ok:
            res.damage.append(f"byte {pos:,} holds a {_NAMES.get(op, hex(op))} record where the "
                              "header should be")
        first = False
        if problem:
            found = _resync(data, pos, extra)
            if found is None:
                if end > size and op in _PARSERS and not sealed:
                    res.ends_early = True  # a record cut off by the end of the file
                else:
                    res.damage.append(f"byte {pos:,} starts {problem}; nothing readable after it")
                break
            nxt, forced = found
            in_summary = in_summary or nxt in extra
            if nxt == pos:
                res.damage.append(f"the length field of the chunk at byte {pos:,} is damaged; "
                                  "the chunk itself is intact and was read")
            else:
                res.damage.append(f"bytes {pos:,}-{nxt:,} are unreadable ({problem} at byte {pos:,}); "
                                  f"reading resumed at the next intact record, byte {nxt:,}")
                res.skipped_bytes += nxt - pos
            pos = nxt
            continue
        if rec is None:  # a private record (opcode >= 0x80): skipped by its length, as the spec says
            pos = end
            continue
        positions[pos] = (end - pos, rec)
        if not isinstance(rec, Chunk | Footer):
            after_chunks.append((pos, end, rec))
        if isinstance(rec, DataEnd):
            in_summary, data_end_pos = True, pos
        elif isinstance(rec, Footer):
            footer = (pos, rec)
        elif in_summary:
            summary.append((pos, end, rec))
            if isinstance(rec, Schema | Channel):
                res.records.append(rec)  # the summary repeats them: recovers lost chunks' channels
        elif isinstance(rec, Chunk):
            info = _ChunkInfo(pos, end - pos, rec, ok=True)
            try:
                inner = _chunk_records(rec)
            except _PARSE_ERRORS:
                info.ok, inner = False, []
                res.corrupt_chunks += 1
                res.damage.append(f"the chunk at byte {pos:,} fails its CRC or does not decompress; "
                                  "its messages are lost, the records around it are intact")
            for off, r in inner:
                if isinstance(r, Message):
                    info.messages[off] = (r.channel_id, r.log_time)
                    data_messages[r.channel_id] += 1
                elif isinstance(r, Schema):
                    data_schemas[r.id] = r
                elif isinstance(r, Channel):
                    data_channels[r.id] = r
                if r is not None:
                    res.records.append(r)
            chunks[pos], last_chunk = info, info
        elif isinstance(rec, MessageIndex):
            if last_chunk is not None:
                last_chunk.index_pos.append(pos)
            _check_message_index(pos, rec, last_chunk, mi_problems)
        else:
            if isinstance(rec, Message):
                data_messages[rec.channel_id] += 1
            elif isinstance(rec, Schema):
                data_schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                data_channels[rec.id] = rec
            elif isinstance(rec, Attachment):
                stored, computed = _attachment_crc(data[pos + _PREFIX:end])
                if stored and stored != computed:
                    res.damage.append(f"the attachment {rec.name!r} at byte {pos:,} fails its CRC")
            res.records.append(rec)
        res.bytes_read = end
        pos = end

    res.index_problems += mi_problems.texts()
    if data_end_pos is not None and not (res.damage or res.corrupt_chunks or mi_problems.by_kind):
        de = positions[data_end_pos][1]
        if (isinstance(de, DataEnd) and de.data_section_crc
                and zlib.crc32(data[:data_end_pos]) != de.data_section_crc):
            res.damage.append(f"the data section (bytes 0-{data_end_pos:,}) fails its CRC: a byte "
                              "was altered that no record's own check covers")
    if footer is not None:
        start = footer[1].summary_start
        if start in positions and (not summary or summary[0][0] != start):
            # The DataEnd record was lost: the footer still says where the summary begins.
            summary = [r for r in after_chunks if r[0] >= start]
        if data_end_pos is None:
            res.damage.append("the DataEnd record that closes the data section is missing or damaged")
        probs = _Problems()
        _check_summary(data, footer, data_end_pos, summary, positions, chunks, data_messages,
                       data_schemas, data_channels, probs)
        res.index_problems += probs.texts()
    elif tail is not None and not res.closed:
        res.damage.append("the footer could not be reached by reading forward")
    return res


def _attachment_crc(body: bytes) -> tuple[int, int]:
    """(stored, computed) CRC of an attachment record body: the spec's CRC covers every field
    before it (times, name, media type, data)."""
    return struct.unpack_from("<I", body, len(body) - 4)[0], zlib.crc32(body[:-4])


def _check_message_index(pos: int, rec: MessageIndex, chunk: _ChunkInfo | None, probs: _Problems) -> None:
    where = f"the MessageIndex at byte {pos:,} (channel {rec.channel_id})"
    if chunk is None:
        probs.add("mi", f"{where} follows no chunk")
        return
    if not chunk.ok:
        return  # the chunk's own damage is already said
    indexed = set()
    for log_time, off in rec.records:
        msg = chunk.messages.get(off)
        if msg is None:
            probs.add("mi", f"{where} points to offset {off:,} in the chunk at byte {chunk.pos:,}, "
                            "where no message starts")
        elif msg != (rec.channel_id, log_time):
            probs.add("mi", f"{where} says channel {rec.channel_id} at log time {log_time} for the "
                            f"message at offset {off:,}, which is channel {msg[0]} at {msg[1]}")
        indexed.add(off)
    have = sum(1 for c, _ in chunk.messages.values() if c == rec.channel_id)
    if len(indexed) != have or len(rec.records) != have:
        probs.add("mi", f"{where} lists {len(rec.records)} messages; the chunk at byte {chunk.pos:,} "
                        f"holds {have} on that channel")


def _check_summary(data: bytes, footer: tuple[int, Footer], data_end_pos: int | None,
                   summary: list[tuple[int, int, McapRecord]],
                   positions: dict[int, tuple[int, McapRecord]], chunks: dict[int, _ChunkInfo],
                   data_messages: Counter[int], schemas: dict[int, Schema],
                   channels: dict[int, Channel], probs: _Problems) -> None:
    fpos, f = footer
    first_summary = summary[0][0] if summary else None
    if f.summary_start and f.summary_start != first_summary:
        probs.add("footer", f"the footer says the summary starts at byte {f.summary_start:,}, "
                            "where no summary record starts")
    if f.summary_crc and f.summary_start:
        crc = zlib.crc32(data[f.summary_start:fpos + _PREFIX + 16])
        if crc != f.summary_crc:
            probs.add("crc", f"the summary (bytes {f.summary_start:,}-{fpos + _FOOTER_LEN:,}) fails the "
                             "footer's CRC: an index or the footer was altered")
    if not f.summary_start:
        return
    chunk_indexes = [r for _, _, r in summary if isinstance(r, ChunkIndex)]
    for ci in chunk_indexes:
        _check_chunk_index(ci, positions, chunks, probs)
    listed = {ci.chunk_start_offset for ci in chunk_indexes}
    for cpos in chunks:
        # no ChunkIndex at all is an unindexed file (the writer's IndexType.NONE or MESSAGE):
        # valid, read by streaming; once there are some, every chunk must be listed
        if chunk_indexes and cpos not in listed:
            probs.add("ci", f"the chunk at byte {cpos:,} is missing from the ChunkIndex records")
    for spos, _, r in summary:
        if isinstance(r, Statistics):
            _check_statistics(spos, r, chunks, data_messages, schemas, channels, positions, probs)
        elif isinstance(r, AttachmentIndex | MetadataIndex):
            want, kind = ((Attachment, "attachment") if isinstance(r, AttachmentIndex)
                          else (Metadata, "metadata"))
            got = positions.get(r.offset)
            if got is None or not isinstance(got[1], want) or got[1].name != r.name or got[0] != r.length:
                probs.add("ai", f"the {kind} index at byte {spos:,} points to byte {r.offset:,}, where "
                                f"no {kind} record {r.name!r} of {r.length:,} bytes starts")
        elif isinstance(r, SummaryOffset):
            stop = r.group_start + r.group_length
            group = [(p, e, x) for p, e, x in summary if r.group_start <= p and e <= stop]
            want = _TYPES.get(r.group_opcode)
            if (want is None or sum(e - p for p, e, _ in group) != r.group_length
                    or not all(isinstance(x, want) for _, _, x in group)):
                probs.add("so", f"the summary offset at byte {spos:,} points to bytes "
                                f"{r.group_start:,}-{r.group_start + r.group_length:,}, which do not hold "
                                f"a group of opcode 0x{r.group_opcode:02x}")
        elif isinstance(r, Schema) and r.id in schemas and schemas[r.id] != r:
            probs.add("rep", f"the summary's copy of schema {r.id} at byte {spos:,} differs from the data's")
        elif isinstance(r, Channel) and r.id in channels and channels[r.id] != r:
            probs.add("rep", f"the summary's copy of channel {r.id} at byte {spos:,} differs from the data's")


_TYPES: dict[int, type] = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.CHUNK_INDEX: ChunkIndex,
                           Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.METADATA_INDEX: MetadataIndex,
                           Opcode.STATISTICS: Statistics}


def _check_chunk_index(ci: ChunkIndex, positions: dict[int, tuple[int, McapRecord]],
                       chunks: dict[int, _ChunkInfo], probs: _Problems) -> None:
    info = chunks.get(ci.chunk_start_offset)
    where = f"the ChunkIndex for byte {ci.chunk_start_offset:,}"
    if info is None:
        probs.add("ci", f"{where} points where no chunk starts")
        return
    c = info.rec
    fields: list[tuple[str, Any, Any]] = [
        ("chunk_length", ci.chunk_length, info.length), ("compression", ci.compression, c.compression),
        ("compressed_size", ci.compressed_size, len(c.data)),
        ("uncompressed_size", ci.uncompressed_size, c.uncompressed_size),
        ("message_start_time", ci.message_start_time, c.message_start_time),
        ("message_end_time", ci.message_end_time, c.message_end_time)]
    for name, said, real in fields:
        if said != real:
            probs.add("ci", f"{where} says {name} {said}; the chunk has {real}")
    real_len = sum(positions[p][0] for p in info.index_pos)
    if ci.message_index_length != real_len:
        probs.add("ci", f"{where} says its message indexes take {ci.message_index_length:,} bytes; "
                        f"they take {real_len:,}")
    for ch, off in ci.message_index_offsets.items():
        got = positions.get(off)
        if got is None or not isinstance(got[1], MessageIndex) or got[1].channel_id != ch:
            probs.add("ci", f"{where} points to byte {off:,} for channel {ch}'s message index, "
                            "where there is none")
    if info.ok and (ci.message_index_offsets or ci.message_index_length or info.index_pos):
        # (a chunk written without message indexes, IndexType.CHUNK, has none to check)
        have = {ch for ch, _ in info.messages.values()}
        if set(ci.message_index_offsets) != have:
            probs.add("ci", f"{where} indexes channels {sorted(ci.message_index_offsets)}; the chunk "
                            f"holds {sorted(have)}")


def _check_statistics(spos: int, st: Statistics, chunks: dict[int, _ChunkInfo], data_messages: Counter[int],
                      schemas: dict[int, Schema], channels: dict[int, Channel],
                      positions: dict[int, tuple[int, McapRecord]], probs: _Problems) -> None:
    if not all(c.ok for c in chunks.values()):
        return  # counts cannot agree once a chunk is lost; that damage is already said
    recs = [r for _, r in positions.values()]
    real = {"message_count": sum(data_messages.values()), "chunk_count": len(chunks),
            "schema_count": len(schemas), "channel_count": len(channels),
            "attachment_count": sum(isinstance(r, Attachment) for r in recs),
            "metadata_count": sum(isinstance(r, Metadata) for r in recs)}
    for name, value in real.items():
        if getattr(st, name) != value:
            probs.add("st", f"the Statistics at byte {spos:,} say {name} {getattr(st, name)}; "
                            f"the file holds {value}")
    said = {k: v for k, v in st.channel_message_counts.items() if v}
    if said != {k: v for k, v in data_messages.items() if v}:
        probs.add("st", f"the Statistics at byte {spos:,} give per-channel message counts that "
                        "differ from the messages in the file")
