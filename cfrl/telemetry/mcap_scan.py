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

This module is the walk itself (:func:`scan`); the record framing and resynchronisation are in
:mod:`cfrl.telemetry.mcap_records`, the summary and index checks in :mod:`cfrl.telemetry.mcap_index`.
"""

from __future__ import annotations

import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field

from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    McapRecord,
    Message,
    MessageIndex,
    Schema,
)

from cfrl.telemetry.mcap_index import ChunkInfo, Problems, check_message_index, check_summary
from cfrl.telemetry.mcap_records import (
    MAGIC,
    PARSE_ERRORS,
    PARSERS,
    PREFIX,
    RECORD_NAMES,
    attachment_crc,
    chunk_at,
    chunk_records,
    header_at,
    parse_record,
    resync,
    tail_footer,
)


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


@dataclass
class _Walk:
    """What the walk keeps beside the result, for the summary and index checks after it."""

    # pos -> (record length incl. prefix, record)
    positions: dict[int, tuple[int, McapRecord]] = field(default_factory=dict)
    chunks: dict[int, ChunkInfo] = field(default_factory=dict)
    summary: list[tuple[int, int, McapRecord]] = field(default_factory=list)
    # every non-chunk record, for the summary
    after_chunks: list[tuple[int, int, McapRecord]] = field(default_factory=list)
    in_summary: bool = False
    last_chunk: ChunkInfo | None = None
    data_end_pos: int | None = None
    footer: tuple[int, Footer] | None = None
    data_messages: Counter[int] = field(default_factory=Counter)
    data_schemas: dict[int, Schema] = field(default_factory=dict)
    data_channels: dict[int, Channel] = field(default_factory=dict)
    mi_problems: Problems = field(default_factory=Problems)


def scan(data: bytes) -> ScanResult:
    """Walk ``data`` (a whole MCAP file) and check it; see the module docstring."""
    res = ScanResult()
    tail = tail_footer(data)
    walk = _walk(data, tail, res)
    if walk is not None:
        _check_after_walk(data, tail, walk, res)
    return res


def _walk(data: bytes, tail: tuple[int, Footer] | None, res: ScanResult) -> _Walk | None:
    """Read ``data`` record by record from the start, into ``res``, resynchronising past damage;
    None when nothing after a damaged opening magic is readable."""
    w = _Walk()
    size = len(data)
    extra = [] if tail is None else [tail[0]] + ([tail[1].summary_start] if tail[1].summary_start else [])

    # A file that still ends with the closing magic was not cut short: damage inside it is damage.
    sealed = size >= 2 * len(MAGIC) and data[-len(MAGIC):] == MAGIC
    pos = len(MAGIC)
    if data[:len(MAGIC)] != MAGIC:
        res.magic_ok = False
        found = (8, None) if header_at(data) else resync(data, 0, extra)
        if found is None:
            return None
        res.damage.append(f"the opening magic bytes are damaged; reading resumed at byte {found[0]:,}")
        res.skipped_bytes += found[0]
        pos, forced = found
    else:
        forced = None
    first = True
    while True:
        if w.footer is not None:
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
        if pos + PREFIX > size:
            res.ends_early = pos < size
            break
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if forced is not None:
            length, forced = forced, None
        end = pos + PREFIX + length
        rec: McapRecord | None = None
        problem = ""
        if op not in PARSERS and end <= size and chunk_at(data, pos) == length:
            res.damage.append(f"the opcode byte of the chunk at byte {pos:,} is damaged "
                              f"(0x{op:02x}); the chunk itself is intact and was read")
            op = Opcode.CHUNK
        if op not in PARSERS and op < 0x80:
            problem = f"an unknown record type 0x{op:02x}"
        elif end > size:
            problem = "a record that runs past the end of the file"
        elif op in PARSERS:
            try:
                rec = parse_record(op, data[pos + PREFIX:end])
            except PARSE_ERRORS:
                problem = f"an unreadable {RECORD_NAMES[op]} record"
        if first and not problem and op != Opcode.HEADER and res.magic_ok:
            res.damage.append(f"byte {pos:,} holds a {RECORD_NAMES.get(op, hex(op))} record where the "
                              "header should be")
        first = False
        if problem:
            found = resync(data, pos, extra)
            if found is None:
                if end > size and op in PARSERS and not sealed:
                    res.ends_early = True  # a record cut off by the end of the file
                else:
                    res.damage.append(f"byte {pos:,} starts {problem}; nothing readable after it")
                break
            nxt, forced = found
            w.in_summary = w.in_summary or nxt in extra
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
        _keep(data, pos, end, rec, w, res)
        res.bytes_read = end
        pos = end
    return w


def _keep(data: bytes, pos: int, end: int, rec: McapRecord, w: _Walk, res: ScanResult) -> None:
    """File the record read whole at bytes ``pos``-``end``: its records into ``res``, what the
    summary checks need into ``w``."""
    w.positions[pos] = (end - pos, rec)
    if not isinstance(rec, Chunk | Footer):
        w.after_chunks.append((pos, end, rec))
    if isinstance(rec, DataEnd):
        w.in_summary, w.data_end_pos = True, pos
    elif isinstance(rec, Footer):
        w.footer = (pos, rec)
    elif w.in_summary:
        w.summary.append((pos, end, rec))
        if isinstance(rec, Schema | Channel):
            res.records.append(rec)  # the summary repeats them: recovers lost chunks' channels
    elif isinstance(rec, Chunk):
        info = ChunkInfo(pos, end - pos, rec, ok=True)
        try:
            inner = chunk_records(rec)
        except PARSE_ERRORS:
            info.ok, inner = False, []
            res.corrupt_chunks += 1
            res.damage.append(f"the chunk at byte {pos:,} fails its CRC or does not decompress; "
                              "its messages are lost, the records around it are intact")
        for off, r in inner:
            if isinstance(r, Message):
                info.messages[off] = (r.channel_id, r.log_time)
                w.data_messages[r.channel_id] += 1
            elif isinstance(r, Schema):
                w.data_schemas[r.id] = r
            elif isinstance(r, Channel):
                w.data_channels[r.id] = r
            if r is not None:
                res.records.append(r)
        w.chunks[pos], w.last_chunk = info, info
    elif isinstance(rec, MessageIndex):
        if w.last_chunk is not None:
            w.last_chunk.index_pos.append(pos)
        check_message_index(pos, rec, w.last_chunk, w.mi_problems)
    else:
        if isinstance(rec, Message):
            w.data_messages[rec.channel_id] += 1
        elif isinstance(rec, Schema):
            w.data_schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            w.data_channels[rec.id] = rec
        elif isinstance(rec, Attachment):
            stored, computed = attachment_crc(data[pos + PREFIX:end])
            if stored and stored != computed:
                res.damage.append(f"the attachment {rec.name!r} at byte {pos:,} fails its CRC")
        res.records.append(rec)


def _check_after_walk(data: bytes, tail: tuple[int, Footer] | None, w: _Walk, res: ScanResult) -> None:
    """Once the file is walked: the data section CRC, and the summary and indexes against the data."""
    summary = w.summary
    res.index_problems += w.mi_problems.texts()
    if w.data_end_pos is not None and not (res.damage or res.corrupt_chunks or w.mi_problems.by_kind):
        de = w.positions[w.data_end_pos][1]
        if (isinstance(de, DataEnd) and de.data_section_crc
                and zlib.crc32(data[:w.data_end_pos]) != de.data_section_crc):
            res.damage.append(f"the data section (bytes 0-{w.data_end_pos:,}) fails its CRC: a byte "
                              "was altered that no record's own check covers")
    if w.footer is not None:
        start = w.footer[1].summary_start
        if start in w.positions and (not summary or summary[0][0] != start):
            # The DataEnd record was lost: the footer still says where the summary begins.
            summary = [r for r in w.after_chunks if r[0] >= start]
        if w.data_end_pos is None:
            res.damage.append("the DataEnd record that closes the data section is missing or damaged")
        probs = Problems()
        check_summary(data, w.footer, w.data_end_pos, summary, w.positions, w.chunks, w.data_messages,
                      w.data_schemas, w.data_channels, probs)
        res.index_problems += probs.texts()
    elif tail is not None and not res.closed:
        res.damage.append("the footer could not be reached by reading forward")
