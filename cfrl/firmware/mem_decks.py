"""Deck-side memories of a CF2.1 as the firmware registers them.

- 1-wire memory (type 0x01), one per attached deck, as ``deck_backend_onewire.c`` serves the
  deck's DS28E05 (112 bytes): header ``[0xEB, usedPins:u32, vid, pid, crc]`` then the
  elements ``[version 0, length, (id, len, text)…, crc]`` (crc = low byte of CRC-32, id 1 the
  board name); the ROM id is the memory's serial.  Deck ids are the drivers' own: Flow deck
  v2 0xBC/0x0F ``bcFlow2``, Lighthouse deck 0xBC/0x10 ``bcLighthouse4``.  Writes change the
  simulated chip for this power-on only: every power-on finds the stock deck (so an erased
  deck is not lost to later runs).
- deck memory (type 0x19, ``deck_memory.c``): size 0x10000000 × 5; at 0 the info section
  (version 3, then per deck two 0x20-byte records: bit field 1 valid/started/read/write/
  upgrade, bit field 2, required hash, required length, base address, name), at 0x1000 the
  command section (writes anywhere below 0x10000000 are accepted, the info section's
  ignored), then one 0x10000000 window per deck memory.  Only the Lighthouse deck has
  one (its FPGA bitstream: hash 0x563a0d3e, 104092 bytes, read, write, upgrade); the bitstream
  itself is not simulated, so its window reads erased flash (0xFF) except where a client wrote.
- deck-controller DFU memory (type 0x20, ``deckctrl_dfu_memory.c``, always registered): below
  0x10000 the header (version 1, deck controllers 0, status "can enable DFU") then zeros, all
  writable but a command byte with both command bits; no device behind the flash window at
  0x10000 (its reads and writes fail).
- memory tester (type 0x15, ``mem.c``): reads give ``addr & 0xff``, writes are checked
  against that pattern.
- lighthouse memory (type 0x14, ``lighthouse_position_est.c``, with the Lighthouse deck):
  per base station a 0x100 page at ``bs·0x100`` with the geometry (origin 3 floats, rotation
  3×3 floats, valid bool: 49 bytes of data in a 52-byte record, the struct's padding) and at
  ``0x1000 + bs·0x100`` the calibration (two sweeps of 7 floats, uid u32, valid bool: 61
  bytes); 4 base stations (a default build), so the memory is 0x1000 + 4·61 = 4340 bytes.  A
  read or write must stay inside one record (the padding included).  The simulated drone
  powers on knowing two base stations (``lighthouse.bsAvailable`` 0x3); its position noise
  model does not use their geometry.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

from cfrl.firmware.memory import TYPE_DECK_MEM, TYPE_DECKCTRL_DFU, TYPE_LH, TYPE_OW, TYPE_TESTER

OW_SIZE = 112
DECK_MEM_WINDOW = 0x10000000
DECK_MAX_COUNT = 4
DECK_INFO_VERSION = 3
DECK_INFO_SIZE = 0x20
DECK_COMMAND_BASE = 0x1000


@dataclass(frozen=True)
class DeckId:
    """A deck driver's identity (``DeckDriver`` vid/pid/name) and what it declares."""

    vid: int
    pid: int
    name: str
    used_gpio: int
    bitstream: tuple[int, int] | None = None
    """(required hash, required size) of a deck memory that can be upgraded, if any."""


DECK_USING_IO_3 = 1 << 6  # deck_core.h
DECKS = {
    "flow": DeckId(0xBC, 0x0F, "bcFlow2", DECK_USING_IO_3),
    "lighthouse": DeckId(0xBC, 0x10, "bcLighthouse4", 0, bitstream=(0x563A0D3E, 104092)),
}


def _crc8(data: bytes) -> int:
    return zlib.crc32(data) & 0xFF


def ow_image(deck: DeckId) -> bytes:
    """The 1-wire EEPROM content of a stock deck (header, name element), erased after."""
    header = struct.pack("<BIBB", 0xEB, deck.used_gpio, deck.vid, deck.pid)
    header += bytes((_crc8(header),))
    name = deck.name.encode("ascii")
    elems = bytes((1, len(name))) + name
    body = bytes((0x00, len(elems))) + elems
    body += bytes((_crc8(body),))
    return (header + body).ljust(OW_SIZE, b"\xff")


class OwMemory:
    """One deck's 1-wire memory (type 0x01)."""

    type = TYPE_OW

    def __init__(self, deck: DeckId, index: int) -> None:
        self.deck = deck
        self.data = bytearray(ow_image(deck))
        # a DS28E05 ROM id: family 0x0D, a serial from the deck's identity and slot, CRC byte
        rom = bytes((0x0D, deck.pid, index, 0xCF, 0x5A, 0x00, 0x00))
        self._serial = rom + bytes((_crc8(rom),))

    @property
    def size(self) -> int:
        return OW_SIZE

    def serial(self) -> bytes:
        return self._serial

    def read(self, addr: int, length: int) -> bytes | None:
        if addr + length > OW_SIZE:
            return None
        return bytes(self.data[addr:addr + length])

    def write(self, addr: int, data: bytes) -> bool:
        if addr + len(data) > OW_SIZE:
            return False
        self.data[addr:addr + len(data)] = data
        return True


class DeckMemory:
    """The deck memory manager (type 0x19) over the attached decks."""

    type = TYPE_DECK_MEM

    def __init__(self, decks: list[DeckId]) -> None:
        self.decks = decks[:DECK_MAX_COUNT]
        self.written: dict[int, int] = {}  # address → byte, what clients wrote to deck windows

    @property
    def size(self) -> int:
        return DECK_MEM_WINDOW * (DECK_MAX_COUNT + 1)

    def serial(self) -> bytes:
        return b""

    def info_section(self) -> bytes:
        out = bytearray((DECK_INFO_VERSION,))
        for nr in range(DECK_MAX_COUNT):
            primary = bytearray(DECK_INFO_SIZE)
            secondary = bytearray(DECK_INFO_SIZE)
            if nr < len(self.decks) and self.decks[nr].bitstream is not None:
                req_hash, req_size = self.decks[nr].bitstream  # type: ignore[misc]
                # valid | started | supports read | supports write | supports upgrade
                primary[0] = 1 | 2 | 4 | 8 | 16
                primary[1] = 0
                struct.pack_into("<III", primary, 2, req_hash, req_size,
                                 (2 * nr + 1) * DECK_MEM_WINDOW)
                name = self.decks[nr].name.encode("ascii")[:17]
                primary[0x0E:0x0E + len(name)] = name
            out += primary + secondary
        return bytes(out)

    def read(self, addr: int, length: int) -> bytes | None:
        if addr + length > self.size:
            return None
        if addr < DECK_MEM_WINDOW:
            info = self.info_section()
            if addr >= DECK_COMMAND_BASE:
                return bytes(length)  # the command section reads 0
            return (info[addr:addr + length]).ljust(length, b"\0")
        section = addr // DECK_MEM_WINDOW - 1
        deck_nr, secondary = section // 2, section % 2
        if deck_nr >= len(self.decks) or secondary or self.decks[deck_nr].bitstream is None:
            return None
        return bytes(self.written.get(a, 0xFF) for a in range(addr, addr + length))

    def write(self, addr: int, data: bytes) -> bool:
        if addr + len(data) > self.size:
            return False
        if addr < DECK_MEM_WINDOW:
            # deck_memory.c:263-283 handleCommandSectionWrite: every write into section 0 is
            # accepted; bytes below the command base (the info section) are dropped, command
            # bytes go to the deck (reset to firmware / bootloader, nothing to reset here)
            return True
        section = addr // DECK_MEM_WINDOW - 1
        deck_nr, secondary = section // 2, section % 2
        if deck_nr >= len(self.decks) or secondary or self.decks[deck_nr].bitstream is None:
            return False
        for i, b in enumerate(data):
            self.written[addr + i] = b
        return True


class DeckCtrlDfuMemory:
    """The deck-controller DFU memory (type 0x20) with no deck controller attached.

    As ``deckctrl_dfu_memory.c``: below ``DFU_WINDOW`` (0x10000) every address reads, bytes 0-2
    the version (1), the number of deck controllers (0) and the status, every other byte 0
    (:122-136); the status is "can enable DFU" alone, since no deck controller answers on
    the DFU I2C address (:84-101).  Every write below 0x10000 is accepted (:155-181) but one
    that sets both command bits in byte 3 (enter DFU and enter firmware), which is refused
    (:160-164).  The window at 0x10000 is the deck controller's flash over I2C, and with no
    device there every read and write fails (:137-145, :182-189); past it nothing answers.

    A single command bit makes the firmware ask the nRF to cut VCC (a power cycle of the STM32
    and the deck controller, :107-117); the twin accepts it and keeps running.
    """

    type = TYPE_DECKCTRL_DFU
    DFU_WINDOW = 0x10000
    FLASH_SIZE = 0x8000  # the STM32C011's 32 KiB
    VERSION = 1
    STATUS_CAN_ENABLE_DFU = 1 << 1
    CMD_BYTE = 3
    CMD_ENTER_DFU = 1 << 0
    CMD_ENTER_FIRMWARE = 1 << 1

    @property
    def size(self) -> int:
        return self.DFU_WINDOW + self.FLASH_SIZE

    def serial(self) -> bytes:
        return b""

    def read(self, addr: int, length: int) -> bytes | None:
        if addr >= self.DFU_WINDOW:
            return None  # dfu_i2c_read fails: no deck controller in DFU mode
        header = (self.VERSION, 0, self.STATUS_CAN_ENABLE_DFU)
        return bytes(header[a] if a < len(header) else 0 for a in range(addr, addr + length))

    def write(self, addr: int, data: bytes) -> bool:
        if addr >= self.DFU_WINDOW:
            return False  # dfu_i2c_write fails likewise
        both = self.CMD_ENTER_DFU | self.CMD_ENTER_FIRMWARE
        i = self.CMD_BYTE - addr
        return not (0 <= i < len(data) and data[i] & both == both)


class TesterMemory:
    """``mem.c``'s memory tester (type 0x15): the pattern ``addr & 0xff``."""

    type = TYPE_TESTER

    def __init__(self) -> None:
        self.write_errors = 0

    @property
    def size(self) -> int:
        return 0x1000

    def serial(self) -> bytes:
        return b""

    def read(self, addr: int, length: int) -> bytes | None:
        return bytes((addr + i) & 0xFF for i in range(length))

    def write(self, addr: int, data: bytes) -> bool:
        for i, b in enumerate(data):
            if b != (addr + i) & 0xFF:
                self.write_errors += 1
                break
        return True


GEO_FORMAT = struct.Struct("<3f9f?")
"""The fields of ``baseStationGeometry_t`` (lighthouse_geometry.h:7-11): origin, rotation, valid."""
GEO_SIZE = 52
"""``sizeof(baseStationGeometry_t)``: the struct is packed but its members are
``aligned(4)``, so the struct is 4-aligned and its 49 bytes are padded to 52; the memory's
bounds check uses the sizeof (lighthouse_position_est.c:97,126)."""
CALIB_FORMAT = struct.Struct("<7f7fI?")
"""``lighthouseCalibration_t`` (lighthouse_types.h:3-18): packed, 61 bytes, no padding."""
LH_MAX_BS = 4
"""``CONFIG_DECK_LIGHTHOUSE_MAX_N_BS``: Kconfig default 4 (src/deck/drivers/src/Kconfig:271-274)."""
LH_PAGE = 0x100
LH_CALIB_START = 0x1000


def _look_at(origin: np.ndarray, target: np.ndarray) -> np.ndarray:
    """A base station rotation matrix whose x axis (its forward direction) points at target."""
    fwd = target - origin
    fwd = fwd / np.linalg.norm(fwd)
    left = np.cross([0.0, 0.0, 1.0], fwd)
    left = left / np.linalg.norm(left)
    up = np.cross(fwd, left)
    return np.column_stack([fwd, left, up])


def default_geometry() -> list[tuple[np.ndarray, np.ndarray]]:
    """Two base stations on opposite corners of a 4 m × 4 m space, 2.5 m up, aimed at the
    origin (the simulated flight space)."""
    out = []
    for origin in (np.array([-2.0, 2.0, 2.5]), np.array([2.0, -2.0, 2.5])):
        out.append((origin, _look_at(origin, np.zeros(3))))
    return out


class LighthouseMemory:
    """The lighthouse geometry and calibration memory (type 0x14)."""

    type = TYPE_LH

    def __init__(self) -> None:
        self.geo = [bytearray(GEO_SIZE) for _ in range(LH_MAX_BS)]
        self.calib = [bytearray(CALIB_FORMAT.size) for _ in range(LH_MAX_BS)]
        for bs, (origin, rot) in enumerate(default_geometry()):
            GEO_FORMAT.pack_into(self.geo[bs], 0, *origin, *rot.reshape(-1), True)
            # an ideal LH2 base station: no sweep errors; uid made up per station
            self.calib[bs][:] = CALIB_FORMAT.pack(*([0.0] * 14), 0x1CF00000 + bs, True)

    @property
    def size(self) -> int:
        # handleMemGetSize: calibStartAddr + sizeof(bsCalibration) (lighthouse_position_est.c:62)
        return LH_CALIB_START + LH_MAX_BS * CALIB_FORMAT.size

    def serial(self) -> bytes:
        return b""

    def _record(self, addr: int, length: int) -> tuple[bytearray, int, int] | None:
        """The record an access falls in, the offset in it and where its valid flag is."""
        if addr < LH_CALIB_START:
            table, base, valid_at = self.geo, 0, GEO_FORMAT.size - 1
        else:
            table, base, valid_at = self.calib, LH_CALIB_START, CALIB_FORMAT.size - 1
        index, offset = divmod(addr - base, LH_PAGE)
        if index >= LH_MAX_BS or offset + length > len(table[index]):
            return None
        return table[index], offset, valid_at

    def read(self, addr: int, length: int) -> bytes | None:
        rec = self._record(addr, length)
        if rec is None:
            return None
        buf, offset, _ = rec
        return bytes(buf[offset:offset + length])

    def write(self, addr: int, data: bytes) -> bool:
        rec = self._record(addr, len(data))
        if rec is None:
            return False
        buf, offset, valid_at = rec
        # as the firmware: the record is invalid until a write that includes its valid flag
        buf[valid_at] = 0
        buf[offset:offset + len(data)] = data
        return True

    def valid_mask(self, calibration: bool = False) -> int:
        """Bit per base station whose geometry (or calibration) is valid."""
        table, valid_at = (self.calib, CALIB_FORMAT.size - 1) if calibration \
            else (self.geo, GEO_FORMAT.size - 1)
        return sum(1 << i for i, rec in enumerate(table) if rec[valid_at])

    def geometry(self, bs: int) -> tuple[list[float], list[list[float]], bool]:
        """Origin (m), rotation matrix rows and valid flag of base station ``bs``."""
        v = GEO_FORMAT.unpack_from(self.geo[bs])
        rot = [list(v[3 + 3 * r:6 + 3 * r]) for r in range(3)]
        return list(v[:3]), rot, bool(v[12])

