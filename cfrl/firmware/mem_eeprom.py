"""The I2C EEPROM as the memory port shows it (memory type 0x00, ``eeprom.c``).

An 8 KiB (``EEPROM_SIZE`` 0x1FFF bytes) 24AA64 holding, as ``configblockeeprom.c`` and
``storage.c`` lay it out:

- at 0 the radio config block v1 (packed): magic ``0x43427830`` (the bytes ``0xBC``),
  version 1, radio channel, radio speed, pitch trim (float), roll trim (float), radio address
  upper byte and lower u32, and a modulo-256 checksum of everything before it.  A drone
  without a stored block shows the firmware's defaults: channel 80, 2 Mbit/s, address
  0xE7E7E7E7E7, trims 0;
- at 1024, 7 KiB long, the key-value store (``kve``) with the persistent parameters: a version
  byte (1), then items ``[full_length:u16, key_length:u8, key, value]`` with keys
  ``prm/group.name`` and the value in the parameter's C type, ended by the tag 0xFFFF;
- erased bytes (0xFF) elsewhere.

The simulated EEPROM file (:class:`~cfrl.firmware.eeprom.Eeprom`) stays the one source: reads
are built from it, and a write is applied to that image and read back into it (a changed
config block is stored as it is; a valid store region replaces the stored parameters; a
write that leaves the store invalid changes no parameter).  As on the drone, a new config
block takes effect at the next power-on, which checks it as ``configblockInit`` does: a v0
block is upgraded to v1, an invalid one replaced by the default block
(:meth:`EepromMemory.power_on`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from cfrl.firmware.cvalues import CType
from cfrl.firmware.eeprom import Eeprom
from cfrl.firmware.memory import TYPE_EEPROM

EEPROM_SIZE = 0x1FFF
CONFIG_MAGIC = 0x43427830
CONFIG_VERSION = 1
CONFIG_FORMAT = struct.Struct("<IBBBffBI")
CONFIG_SIZE = CONFIG_FORMAT.size + 1  # + checksum
KVE_START = 1024
KVE_LENGTH = 7 * 1024
KVE_VERSION = 1
KVE_END_TAG = 0xFFFF
PARAM_PREFIX = "prm/"
BLOB_CONFIG = "configblock"

DEFAULT_CHANNEL = 80
DEFAULT_SPEED = 2  # 0 250K, 1 1M, 2 2M
DEFAULT_ADDRESS = 0xE7E7E7E7E7


def config_block(channel: int = DEFAULT_CHANNEL, speed: int = DEFAULT_SPEED,
                 pitch_trim: float = 0.0, roll_trim: float = 0.0,
                 address: int = DEFAULT_ADDRESS) -> bytes:
    """A v1 config block with its checksum."""
    body = CONFIG_FORMAT.pack(CONFIG_MAGIC, CONFIG_VERSION, channel, speed, pitch_trim,
                              roll_trim, (address >> 32) & 0xFF, address & 0xFFFFFFFF)
    return body + bytes((sum(body) & 0xFF,))


def config_block_valid(block: bytes) -> bool:
    """Magic, version and checksum as ``configblockInit`` checks them."""
    if len(block) < CONFIG_SIZE:
        return False
    magic, version = struct.unpack_from("<IB", block)
    return magic == CONFIG_MAGIC and version == CONFIG_VERSION and \
        sum(block[:CONFIG_SIZE - 1]) & 0xFF == block[CONFIG_SIZE - 1]


CONFIG_V0_FORMAT = struct.Struct("<IBBBff")
"""``configblock_v0_s`` (configblockeeprom.c:47-58) without its checksum: no radio address."""
CONFIG_V0_SIZE = CONFIG_V0_FORMAT.size + 1
CONFIG_HEADER_SIZE = 5  # magic and version (HEADER_SIZE_BYTES)


def config_block_at_power_on(stored: bytes) -> bytes | None:
    """The config block ``configblockInit`` leaves in the EEPROM (configblockeeprom.c:120-190),
    or None when it keeps ``stored`` as it is.

    A v1 block with the magic and a good checksum is kept (:132-141).  A v0 block whose own
    checksum is good is upgraded: its content (channel, speed, trims) copied over the default
    v1 block, whose radio address it lacks, and written with a new checksum (:148-162,
    :219-271).  Anything else (no magic, a bad checksum, a version past 1, a v0 block with a
    bad checksum) is replaced by the default block (:142-146, :164-168, :179-192).
    """
    if config_block_valid(stored):
        return None
    if len(stored) >= CONFIG_V0_SIZE:
        magic, version = struct.unpack_from("<IB", stored)
        v0_ok = sum(stored[:CONFIG_V0_SIZE - 1]) & 0xFF == stored[CONFIG_V0_SIZE - 1]
        if magic == CONFIG_MAGIC and version == 0 and v0_ok:
            _, _, channel, speed, pitch, roll = CONFIG_V0_FORMAT.unpack_from(stored)
            return config_block(channel, speed, pitch, roll)
    return config_block()


def kve_image(items: dict[str, bytes]) -> bytes:
    """The store region: version, ``[full_length, key_length, key, value]`` items, end tag."""
    out = bytearray((KVE_VERSION,))
    for key, value in items.items():
        k = key.encode("ascii")
        out += struct.pack("<HB", 3 + len(k) + len(value), len(k)) + k + value
    out += struct.pack("<H", KVE_END_TAG)
    if len(out) > KVE_LENGTH:
        raise ValueError("persistent parameters overflow the EEPROM's key-value store")
    return bytes(out).ljust(KVE_LENGTH, b"\xff")


def kve_items(region: bytes) -> dict[str, bytes] | None:
    """The items of a store region (holes skipped), or None when it is not a valid store."""
    if not region or region[0] != KVE_VERSION:
        return None
    items: dict[str, bytes] = {}
    addr = 1
    while addr + 2 <= len(region):
        full, = struct.unpack_from("<H", region, addr)
        if full == KVE_END_TAG:
            return items
        if full < 3 or addr + full > len(region):
            return None
        key_len = region[addr + 2]
        if key_len:  # key length 0 is a hole left by a deletion
            key = region[addr + 3:addr + 3 + key_len]
            try:
                items[key.decode("ascii")] = bytes(region[addr + 3 + key_len:addr + full])
            except UnicodeDecodeError:
                return None
        addr += full
    return None


class EepromMemory:
    """Memory type 0x00 over the simulated EEPROM file.

    ``ctype_of(name)`` gives a parameter's C type (None for names the table does not have:
    those are left out of the image, as the firmware skips unknown keys at boot).
    """

    type = TYPE_EEPROM

    def __init__(self, eeprom: Eeprom, ctype_of: Callable[[str], CType | None]) -> None:
        self.eeprom = eeprom
        self.ctype_of = ctype_of

    @property
    def size(self) -> int:
        return EEPROM_SIZE

    def serial(self) -> bytes:
        return b""

    def power_on(self) -> bool:
        """Check the stored config block as ``configblockInit`` does at start-up and write back
        what it leaves (an upgraded or default block); False when that write fails.  No
        stored block reads as erased flash, for which the firmware writes the default block:
        :meth:`config` serves that default already, so nothing is written."""
        stored = self.eeprom.load_blob(BLOB_CONFIG)
        if stored is None:
            return True
        fixed = config_block_at_power_on(stored.ljust(CONFIG_SIZE, b"\xff")[:CONFIG_SIZE])
        return fixed is None or self.eeprom.store_blob(BLOB_CONFIG, fixed)

    def config(self) -> bytes:
        """The stored config block, or the firmware's default one."""
        block = self.eeprom.load_blob(BLOB_CONFIG)
        return block if block is not None and len(block) == CONFIG_SIZE else config_block()

    def _kve_items(self) -> dict[str, bytes]:
        items = {}
        for name, value in sorted(self.eeprom.load().items()):
            ctype = self.ctype_of(name)
            if ctype is not None:
                items[PARAM_PREFIX + name] = ctype.pack(value)
        return items

    def image(self) -> bytearray:
        """Every byte of the EEPROM as the drone holds it now."""
        img = bytearray(b"\xff" * EEPROM_SIZE)
        block = self.config()
        img[:len(block)] = block
        img[KVE_START:KVE_START + KVE_LENGTH] = kve_image(self._kve_items())[:EEPROM_SIZE - KVE_START]
        return img

    def read(self, addr: int, length: int) -> bytes | None:
        if addr + length > EEPROM_SIZE:
            return None
        return bytes(self.image()[addr:addr + length])

    def write(self, addr: int, data: bytes) -> bool:
        if addr + len(data) > EEPROM_SIZE:
            return False
        img = self.image()
        before_cfg = bytes(img[:CONFIG_SIZE])
        before_kve = bytes(img[KVE_START:])
        img[addr:addr + len(data)] = data
        ok = True
        if bytes(img[:CONFIG_SIZE]) != before_cfg:
            ok = self.eeprom.store_blob(BLOB_CONFIG, bytes(img[:CONFIG_SIZE]))
        region = bytes(img[KVE_START:])
        if region != before_kve:
            items = kve_items(region)
            if items is not None:
                params: dict[str, float | int] = {}
                for key, raw in items.items():
                    name = key[len(PARAM_PREFIX):]
                    ctype = self.ctype_of(name) if key.startswith(PARAM_PREFIX) else None
                    if ctype is not None and len(raw) == ctype.size:
                        params[name] = ctype.unpack(raw)
                ok = self.eeprom.replace_params(params) and ok
        return ok
