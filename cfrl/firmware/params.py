"""The parameter subsystem (CRTP port 2) of the simulated firmware.

Channels as ``param_task.c`` serves them: 0 TOC (``[0x03]`` info, ``[0x02, id]`` item), 1 read
``[id:u16]`` → ``[id:u16, 0, value]``, 2 write ``[id:u16, value]`` echoed, 3 misc (set by name,
extended type, persistent store / get-state / clear, default value).  The firmware accepts
what it is sent (no bounds check): a write of a read-only parameter is ignored without a reply,
as the firmware does; an unknown id is answered with ENOENT.

Other parts of the firmware react to writes through hooks (:meth:`ParamTable.on_write`).
"""

from __future__ import annotations

import errno
import struct
from collections.abc import Callable, Sequence

from cfrl.firmware.catalog import ParamSpec
from cfrl.firmware.crtp import Packet, reply
from cfrl.firmware.eeprom import Eeprom
from cfrl.firmware.toc import Toc

TOC_CH, READ_CH, WRITE_CH, MISC_CH = 0, 1, 2, 3
CMD_TOC_ITEM_V2, CMD_TOC_INFO_V2 = 2, 3
MISC_SETBYNAME = 0
MISC_VALUE_UPDATED = 1
MISC_GET_EXTENDED_TYPE = 2
MISC_PERSISTENT_STORE = 3
MISC_PERSISTENT_GET_STATE = 4
MISC_PERSISTENT_CLEAR = 5
MISC_GET_DEFAULT_VALUE = 6
MISC_GET_EXTENDED_TYPE_V2 = 7
MISC_GET_DEFAULT_VALUE_V2 = 8
EXTENDED_PERSISTENT = 1

Hook = Callable[[str, float | int], None]


class ParamTable:
    """Current values of every parameter, with persistence and write hooks."""

    def __init__(self, specs: Sequence[ParamSpec], eeprom: Eeprom) -> None:
        self.specs = list(specs)
        self.toc = Toc("param", [s.entry for s in self.specs])
        self.eeprom = eeprom
        self.values: list[float | int] = [s.default for s in self.specs]
        self._hooks: dict[str, list[Hook]] = {}
        self.stored_at_boot: dict[str, float | int] = {}

    def load_eeprom(self) -> None:
        """Apply the stored values of persistent parameters (power-on), without hooks."""
        for name, value in self.eeprom.load().items():
            i = self.toc.ids.get(name)
            if i is not None and self.specs[i].persistent:
                self.values[i] = self.specs[i].entry.ctype.convert(value)
                self.stored_at_boot[name] = self.values[i]

    def on_write(self, name: str, hook: Hook) -> None:
        """Call ``hook(name, value)`` after every write of ``name`` (or of a whole group when
        ``name`` ends with ``.*``)."""
        self._hooks.setdefault(name, []).append(hook)

    def __getitem__(self, name: str) -> float | int:
        return self.values[self.toc.ids[name]]

    def set_local(self, name: str, value: float | int) -> None:
        """Set a value from inside the firmware (no hooks, no notification)."""
        i = self.toc.ids[name]
        self.values[i] = self.specs[i].entry.ctype.convert(value)

    def write(self, ident: int, value: float | int) -> None:
        """Set a value as a client write does, then run the hooks."""
        spec = self.specs[ident]
        self.values[ident] = spec.entry.ctype.convert(value)
        name = spec.entry.full_name
        for key in (name, spec.entry.group + ".*"):
            for hook in self._hooks.get(key, ()):
                hook(name, self.values[ident])

    def by_name(self) -> dict[str, float | int]:
        """Every value by ``group.name``."""
        return {s.entry.full_name: v for s, v in zip(self.specs, self.values, strict=True)}


class ParamService:
    """Answers CRTP port 2 from a :class:`ParamTable`."""

    def __init__(self, table: ParamTable) -> None:
        self.table = table

    def handle(self, pk: Packet) -> list[Packet]:
        """Replies to one packet (possibly none); malformed packets are ignored."""
        if pk.channel == TOC_CH:
            return self._toc(pk)
        if len(pk.data) < 2:
            return []
        ident = struct.unpack_from("<H", pk.data, 0)[0]
        if pk.channel == READ_CH:
            return [self._read(pk, ident)]
        if pk.channel == WRITE_CH:
            return self._write(pk, ident)
        return self._misc(pk)

    def _toc(self, pk: Packet) -> list[Packet]:
        toc = self.table.toc
        if pk.data[:1] == bytes((CMD_TOC_INFO_V2,)):
            return [reply(pk, struct.pack("<BHI", CMD_TOC_INFO_V2, len(toc), toc.crc))]
        if pk.data[:1] == bytes((CMD_TOC_ITEM_V2,)) and len(pk.data) >= 3:
            ident = struct.unpack_from("<H", pk.data, 1)[0]
            if toc.get(ident) is None:
                return [reply(pk, bytes((CMD_TOC_ITEM_V2,)))]
            return [reply(pk, struct.pack("<BH", CMD_TOC_ITEM_V2, ident) + toc.item_payload(ident))]
        return []

    def _read(self, pk: Packet, ident: int) -> Packet:
        spec = self.table.toc.get(ident)
        if spec is None:
            return reply(pk, struct.pack("<HB", ident, errno.ENOENT))
        value = self.table.values[ident]
        return reply(pk, struct.pack("<HB", ident, 0) + spec.ctype.pack(value))

    def _write(self, pk: Packet, ident: int) -> list[Packet]:
        t = self.table
        entry = t.toc.get(ident)
        if entry is None:
            return [reply(pk, struct.pack("<HB", ident, errno.ENOENT))]
        if t.specs[ident].readonly:
            return []
        try:
            value = entry.ctype.unpack(pk.data[2:])
        except ValueError:
            return []  # truncated value: nothing to write
        t.write(ident, value)
        return [reply(pk, pk.data[: 2 + entry.ctype.size])]

    def _misc(self, pk: Packet) -> list[Packet]:
        cmd = pk.data[0]
        if cmd == MISC_SETBYNAME:
            return self._set_by_name(pk)
        if len(pk.data) < 3:
            return []
        ident = struct.unpack_from("<H", pk.data, 1)[0]
        head = pk.data[:3]
        t = self.table
        spec = t.specs[ident] if 0 <= ident < len(t.specs) else None
        if cmd in (MISC_GET_EXTENDED_TYPE, MISC_GET_EXTENDED_TYPE_V2):
            if spec is None or not spec.persistent:
                return [reply(pk, head + bytes((errno.ENOENT,)))]
            body = bytes((0, EXTENDED_PERSISTENT)) if cmd == MISC_GET_EXTENDED_TYPE_V2 \
                else bytes((EXTENDED_PERSISTENT,))
            return [reply(pk, head + body)]
        if cmd == MISC_PERSISTENT_STORE:
            ok = spec is not None and spec.persistent and t.eeprom.store(
                spec.entry.full_name, t.values[ident])
            return [reply(pk, head + bytes((0 if ok else errno.ENOENT,)))]
        if cmd == MISC_PERSISTENT_CLEAR:
            ok = spec is not None and t.eeprom.delete(spec.entry.full_name)
            return [reply(pk, head + bytes((0 if ok else errno.ENOENT,)))]
        if cmd == MISC_PERSISTENT_GET_STATE:
            if spec is None:
                return [reply(pk, head + bytes((errno.ENOENT,)))]
            ctype = spec.entry.ctype
            stored = t.eeprom.fetch(spec.entry.full_name)
            if stored is None:
                return [reply(pk, head + bytes((0,)) + ctype.pack(spec.default))]
            return [reply(pk, head + bytes((1,)) + ctype.pack(spec.default) + ctype.pack(stored))]
        if cmd in (MISC_GET_DEFAULT_VALUE, MISC_GET_DEFAULT_VALUE_V2):
            if spec is None or spec.readonly:
                return [reply(pk, head + bytes((errno.ENOENT,)))]
            status = bytes((0,)) if cmd == MISC_GET_DEFAULT_VALUE_V2 else b""
            return [reply(pk, head + status + spec.entry.ctype.pack(spec.default))]
        return []

    def _set_by_name(self, pk: Packet) -> list[Packet]:
        # [0, group\0, name\0, type, value]: answered with [0, group\0, name\0, error]
        parts = pk.data[1:].split(b"\0", 2)
        if len(parts) < 3 or not parts[2]:
            return []
        group, name, rest = parts
        head = pk.data[: 1 + len(group) + 1 + len(name) + 1]
        ident = self.table.toc.ids.get(f"{group.decode(errors='replace')}.{name.decode(errors='replace')}")
        if ident is None:
            return [reply(pk, head + bytes((errno.ENOENT,)))]
        spec = self.table.specs[ident]
        if rest[0] != spec.entry.type_byte & 0x0F:
            return [reply(pk, head + bytes((errno.EINVAL,)))]
        if spec.readonly:
            return [reply(pk, head + bytes((errno.EACCES,)))]
        try:
            value = spec.entry.ctype.unpack(rest[1:])
        except ValueError:
            return [reply(pk, head + bytes((errno.EINVAL,)))]
        self.table.write(ident, value)
        return [reply(pk, head + bytes((0,)))]
