"""A table of contents (TOC): the numbered list of log variables or parameters.

Ids are positions in the list.  The CRC that cflib uses to key its TOC cache is computed from
the content (kind, type byte, group and name of every entry), so two TOCs with different
content never share a cache file and the log and parameter TOCs never collide.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

from cfrl.firmware.cvalues import CType

MAX_NAME = 26
"""``group\\0name\\0`` must fit a TOC item reply (the firmware asserts on longer names)."""


@dataclass(frozen=True)
class TocEntry:
    """One variable: ``group.name`` of C type ``ctype``; ``type_byte`` is what the TOC sends
    (the type code, plus flag bits for parameters)."""

    group: str
    name: str
    ctype: CType
    type_byte: int

    @property
    def full_name(self) -> str:
        return f"{self.group}.{self.name}"


class Toc:
    """An immutable list of entries with lookup by id and by ``group.name``."""

    def __init__(self, kind: str, entries: Sequence[TocEntry]) -> None:
        self.kind = kind
        self.entries: tuple[TocEntry, ...] = tuple(entries)
        self.ids: dict[str, int] = {}
        for i, e in enumerate(self.entries):
            if len(e.group) + len(e.name) + 2 > MAX_NAME:
                raise ValueError(f"{kind} TOC name {e.full_name!r} is too long for CRTP")
            if e.full_name in self.ids:
                raise ValueError(f"{kind} TOC has {e.full_name!r} twice")
            self.ids[e.full_name] = i
        self.crc = self._crc()

    def _crc(self) -> int:
        crc = zlib.crc32(f"cfrl-sim {self.kind} toc\0".encode())
        for e in self.entries:
            crc = zlib.crc32(bytes((e.type_byte,)) + f"{e.group}\0{e.name}\0".encode(), crc)
        return crc & 0xFFFFFFFF

    def __len__(self) -> int:
        return len(self.entries)

    def get(self, ident: int) -> TocEntry | None:
        """The entry with id ``ident``, or None."""
        return self.entries[ident] if 0 <= ident < len(self.entries) else None

    def item_payload(self, ident: int) -> bytes:
        """``[type, group\\0, name\\0]`` for a TOC item reply (entry must exist)."""
        e = self.entries[ident]
        return bytes((e.type_byte,)) + f"{e.group}\0{e.name}\0".encode()
