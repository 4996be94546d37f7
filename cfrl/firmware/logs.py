"""The log subsystem (CRTP port 5) of the simulated firmware.

Channel 0 serves the TOC, channel 1 the block commands of ``log.c`` (create/append v2 with
3-byte ``[fetch_type | stored_type << 4, id:u16]`` ops, start with a period in 10 ms or v2 in
ms, stop, delete, reset), each answered ``[cmd, block, error]`` with the firmware's errno
values (ENOENT, EEXIST, E2BIG, ENOMEM, ENOEXEC: cflib decodes only these, so no other code is
ever sent).  Running blocks send
``[block, timestamp_ms:u24, values…]`` on channel 2 at their period, timestamps in onboard
milliseconds since power-on.  At most 16 blocks, 128 ops in all, 26 data bytes per block.

A block that falls behind (the host stalled the simulation) sends one packet with fresh
values and re-arms, rather than a burst of stale ones.  When the link goes down (no packet
for a second) the firmware forgets every block, as ``log.c`` does.
"""

from __future__ import annotations

import errno
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from cfrl.firmware.crtp import PORT_LOG, Packet, reply
from cfrl.firmware.cvalues import LOG_TYPE_CODES, CType
from cfrl.firmware.toc import Toc, TocEntry

TOC_CH, CONTROL_CH, DATA_CH = 0, 1, 2
CMD_TOC_ITEM_V2, CMD_TOC_INFO_V2 = 2, 3
CONTROL_DELETE_BLOCK = 2
CONTROL_START_BLOCK = 3
CONTROL_STOP_BLOCK = 4
CONTROL_RESET = 5
CONTROL_CREATE_BLOCK_V2 = 6
CONTROL_APPEND_BLOCK_V2 = 7
CONTROL_START_BLOCK_V2 = 8
MAX_BLOCKS = 16
MAX_OPS = 128
MAX_LEN = 26
MEMORY_VARIABLE = 0xFFFF

Getter = Callable[[], float | int]


@dataclass
class _Op:
    getter: Getter
    stored: CType
    fetch: CType


@dataclass
class LogBlock:
    """A client's log configuration: ops, period (ms, 0 = stopped) and its destination."""

    ident: int
    ops: list[_Op] = field(default_factory=list)
    period_ms: int = 0
    next_due_ms: int = 0
    client: Any = None

    @property
    def length(self) -> int:
        return sum(op.fetch.size for op in self.ops)


class LogTable:
    """The log TOC with a getter per variable."""

    def __init__(self, entries: Sequence[TocEntry], getters: dict[str, Getter]) -> None:
        self.toc = Toc("log", entries)
        missing = [e.full_name for e in entries if e.full_name not in getters]
        if missing:
            raise ValueError(f"log variables without a source: {', '.join(missing[:5])}")
        self.getters = [getters[e.full_name] for e in entries]


class LogService:
    """Answers CRTP port 5 and streams the running blocks."""

    def __init__(self, table: LogTable) -> None:
        self.table = table
        self.blocks: dict[int, LogBlock] = {}

    def reset(self) -> None:
        self.blocks.clear()

    def handle(self, pk: Packet, client: Any, now_ms: int) -> list[Packet]:
        """Replies to one packet; malformed ones are ignored (TOC) or refused (control)."""
        if not pk.data:
            return []
        if pk.channel == TOC_CH:
            return self._toc(pk)
        if pk.channel == CONTROL_CH:
            return [self._control(pk, client, now_ms)]
        return []

    def _toc(self, pk: Packet) -> list[Packet]:
        toc = self.table.toc
        cmd = pk.data[0]
        if cmd == CMD_TOC_INFO_V2:
            return [reply(pk, struct.pack("<BHIBB", cmd, len(toc), toc.crc, MAX_BLOCKS, MAX_OPS))]
        if cmd == CMD_TOC_ITEM_V2 and len(pk.data) >= 3:
            ident = struct.unpack_from("<H", pk.data, 1)[0]
            if toc.get(ident) is None:
                return [reply(pk, bytes((cmd,)))]
            return [reply(pk, struct.pack("<BH", cmd, ident) + toc.item_payload(ident))]
        return []

    def _control(self, pk: Packet, client: Any, now_ms: int) -> Packet:
        cmd = pk.data[0]
        block = pk.data[1] if len(pk.data) > 1 else 0
        if cmd == CONTROL_RESET:
            self.reset()
            result = 0
        elif len(pk.data) < 2:
            result = errno.ENOEXEC
        elif cmd == CONTROL_CREATE_BLOCK_V2:
            result = self._create(block, pk.data[2:], client)
        elif cmd == CONTROL_APPEND_BLOCK_V2:
            result = self._append(block, pk.data[2:])
        elif cmd == CONTROL_START_BLOCK:
            period = pk.data[2] * 10 if len(pk.data) > 2 else 0
            result = self._start(block, period, client, now_ms)
        elif cmd == CONTROL_START_BLOCK_V2:
            period = struct.unpack_from("<H", pk.data, 2)[0] if len(pk.data) >= 4 else 0
            result = self._start(block, period, client, now_ms)
        elif cmd == CONTROL_STOP_BLOCK:
            result = self._stop(block)
        elif cmd == CONTROL_DELETE_BLOCK:
            result = errno.ENOENT if self.blocks.pop(block, None) is None else 0
        else:
            result = errno.ENOEXEC
        return reply(pk, bytes((cmd, block, result)))

    def _ops_in_use(self) -> int:
        return sum(len(b.ops) for b in self.blocks.values())

    def _create(self, block: int, settings: bytes, client: Any) -> int:
        if block in self.blocks:
            return errno.EEXIST
        if len(self.blocks) >= MAX_BLOCKS:
            return errno.ENOMEM
        self.blocks[block] = LogBlock(block, client=client)
        return self._append(block, settings)

    def _append(self, block: int, settings: bytes) -> int:
        blk = self.blocks.get(block)
        if blk is None:
            return errno.ENOENT
        i = 0
        while i + 3 <= len(settings):
            type_byte = settings[i]
            ident = struct.unpack_from("<H", settings, i + 1)[0]
            i += 3
            fetch = LOG_TYPE_CODES.get(type_byte & 0x0F)
            if fetch is None:
                return errno.ENOENT  # no such type: refused with a code cflib can decode
            if blk.length + fetch.size > MAX_LEN:
                return errno.E2BIG
            if self._ops_in_use() >= MAX_OPS:
                return errno.ENOMEM
            if ident == MEMORY_VARIABLE:
                # a raw memory address follows; there is no memory to read in a simulation
                i += 4
                stored = LOG_TYPE_CODES.get(type_byte >> 4, fetch)
                blk.ops.append(_Op(lambda: 0, stored, fetch))
                continue
            entry = self.table.toc.get(ident)
            if entry is None:
                return errno.ENOENT
            blk.ops.append(_Op(self.table.getters[ident], entry.ctype, fetch))
        return 0

    def _start(self, block: int, period_ms: int, client: Any, now_ms: int) -> int:
        blk = self.blocks.get(block)
        if blk is None:
            return errno.ENOENT
        blk.client = client
        blk.period_ms = period_ms
        # period 0 is a single shot, sent on the next tick
        blk.next_due_ms = now_ms + period_ms if period_ms > 0 else now_ms
        if period_ms == 0:
            blk.period_ms = -1
        return 0

    def _stop(self, block: int) -> int:
        blk = self.blocks.get(block)
        if blk is None:
            return errno.ENOENT
        blk.period_ms = 0
        return 0

    def due(self, now_ms: int) -> list[tuple[Packet, Any]]:
        """Data packets of the blocks due at ``now_ms``, with their destinations."""
        out = []
        for blk in self.blocks.values():
            if blk.period_ms == 0 or now_ms < blk.next_due_ms:
                continue
            out.append((self._packet(blk, now_ms), blk.client))
            if blk.period_ms < 0:
                blk.period_ms = 0
                continue
            blk.next_due_ms += blk.period_ms
            if blk.next_due_ms <= now_ms:
                blk.next_due_ms = now_ms + blk.period_ms
        return out

    @staticmethod
    def _packet(blk: LogBlock, now_ms: int) -> Packet:
        ts = now_ms & 0xFFFFFF
        body = bytearray((blk.ident, ts & 0xFF, (ts >> 8) & 0xFF, ts >> 16))
        for op in blk.ops:
            # the value as stored in its C type, then converted to the fetch type
            body += op.fetch.pack(op.stored.convert(op.getter()))
        return Packet(PORT_LOG, DATA_CH, bytes(body))
