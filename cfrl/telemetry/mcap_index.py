"""The summary and index checks of the file walk (:func:`cfrl.telemetry.mcap_scan.scan`).

Once the whole file is walked, the summary is checked the way an indexed reader relies on it:
the footer's summary CRC; each ChunkIndex against the chunk at its offset; each MessageIndex
entry against the message at that offset inside the chunk before it; Statistics, attachment
and metadata indexes and summary offsets against what the data holds.  A file written without
indexes (no ChunkIndex, no MessageIndex records) is valid; what it has is checked.  Each
problem is one sentence with byte offsets into the file; :class:`Problems` spells out a few of
each kind and counts the rest.
"""

from __future__ import annotations

import zlib
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from typing import Any

from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    McapRecord,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from cfrl.telemetry.mcap_records import FOOTER_LEN, PREFIX

_MAX_LISTED = 3  # problems of one kind spelled out; the rest are counted


@dataclass
class ChunkInfo:
    """A chunk as the walk found it: where, how long, whether it read, and what is inside."""

    pos: int
    length: int
    rec: Chunk
    ok: bool
    messages: dict[int, tuple[int, int]] = field(default_factory=dict)  # offset -> (channel, log_time)
    index_pos: list[int] = field(default_factory=list)  # MessageIndex records after it


class Problems:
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


def check_message_index(pos: int, rec: MessageIndex, chunk: ChunkInfo | None, probs: Problems) -> None:
    """A MessageIndex record against the chunk before it (``chunk``; None: there is none)."""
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


def check_summary(data: bytes, footer: tuple[int, Footer], data_end_pos: int | None,
                  summary: list[tuple[int, int, McapRecord]],
                  positions: dict[int, tuple[int, McapRecord]], chunks: dict[int, ChunkInfo],
                  data_messages: Counter[int], schemas: dict[int, Schema],
                  channels: dict[int, Channel], probs: Problems) -> None:
    """The footer, summary CRC, ChunkIndex, Statistics, attachment/metadata indexes and summary
    offsets against the data the walk found (see the module docstring)."""
    fpos, f = footer
    first_summary = summary[0][0] if summary else None
    if f.summary_start and f.summary_start != first_summary:
        probs.add("footer", f"the footer says the summary starts at byte {f.summary_start:,}, "
                            "where no summary record starts")
    if f.summary_crc and f.summary_start:
        crc = zlib.crc32(data[f.summary_start:fpos + PREFIX + 16])
        if crc != f.summary_crc:
            probs.add("crc", f"the summary (bytes {f.summary_start:,}-{fpos + FOOTER_LEN:,}) fails the "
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
                       chunks: dict[int, ChunkInfo], probs: Problems) -> None:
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


def _check_statistics(spos: int, st: Statistics, chunks: dict[int, ChunkInfo], data_messages: Counter[int],
                      schemas: dict[int, Schema], channels: dict[int, Channel],
                      positions: dict[int, tuple[int, McapRecord]], probs: Problems) -> None:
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
