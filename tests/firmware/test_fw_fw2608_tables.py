"""Tables, memories and the controller read-back as firmware 2026.08 (54f31e24) has them.

Each expectation is read off the firmware's C (file:line given beside it) and exercised
through the twin's CRTP interface: parameter reads and writes on port 2, memory reads and
writes on port 4, high-level commands on port 8.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions


class Rig:
    """A firmware over raw CRTP with a recording emitter."""

    def __init__(self, tmp_path: Path, **opts: object) -> None:
        self.out: list[bytes] = []
        self.fw = Firmware(SimOptions(eeprom=tmp_path / "e.json", **opts),  # type: ignore[arg-type]
                           lambda raw, client: self.out.append(raw))

    def send(self, port: int, channel: int, data: bytes) -> list[bytes]:
        n = len(self.out)
        self.fw.receive(bytes((port << 4 | channel,)) + data, "me")
        # the replies on the port asked (console lines go out on port 0 beside them)
        return [raw for raw in self.out[n:] if raw[0] >> 4 == port]

    def ident(self, name: str) -> int:
        return self.fw.params.toc.ids[name]

    def read_u8(self, name: str) -> int:
        (raw,) = self.send(2, 1, struct.pack("<H", self.ident(name)))
        assert raw[3] == 0  # no error
        return raw[4]

    def write_u8(self, name: str, value: int) -> bytes:
        (raw,) = self.send(2, 2, struct.pack("<HB", self.ident(name), value))
        return raw


# -- 1. stabilizer.controller ---------------------------------------------------------------

def test_controller_reads_back_the_pid_from_power_on(tmp_path: Path) -> None:
    # stabilizer.c:182,187 controllerInit(ControllerTypeAutoSelect) then
    # controllerType = controllerGetType(); controller.c:48-66 auto on a default cf2 build
    # (no CONFIG_CONTROLLER_* chosen) is DEFAULT_CONTROLLER = ControllerTypePID (1)
    r = Rig(tmp_path)
    assert r.read_u8("stabilizer.controller") == 1
    assert r.fw.stabilizer.controller == "pid"


def test_controller_write_reads_back_what_flies(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    # the echo is the packet as sent (param_logic.c paramWriteProcess sends pk back)
    assert r.write_u8("stabilizer.controller", 2)[-1] == 2
    assert r.read_u8("stabilizer.controller") == 2 and r.fw.stabilizer.controller == "mellinger"
    # stabilizer.c:235-238: 0 differs from controllerGetType() (2), controllerInit(0) picks
    # the PID and controllerGetType() (1) is written back
    assert r.write_u8("stabilizer.controller", 0)[-1] == 0
    assert r.read_u8("stabilizer.controller") == 1 and r.fw.stabilizer.controller == "pid"
    # controller.c:40-43: a type >= ControllerType_COUNT (6) is ignored, so the parameter gets
    # the controller that stays (stabilizer.c:237), with no console line
    r.write_u8("stabilizer.controller", 2)
    lines = len(r.fw.console_lines)
    r.write_u8("stabilizer.controller", 9)
    assert r.read_u8("stabilizer.controller") == 2 and r.fw.stabilizer.controller == "mellinger"
    assert len(r.fw.console_lines) == lines


@pytest.mark.parametrize("value", [3])
def test_unsimulated_controllers_keep_and_name_the_one_flying(tmp_path: Path, value: int) -> None:
    # INDI flies in the firmware (controller.c:27-33); the twin does not have it, keeps the
    # PID, says so, and reads back the PID as for a type it cannot take (the Brescianini, 4,
    # and the Lee, 5, fly: tests/firmware/test_fw_lee.py)
    r = Rig(tmp_path)
    r.write_u8("stabilizer.controller", value)
    assert r.fw.stabilizer.controller == "pid"
    assert r.read_u8("stabilizer.controller") == 1
    assert "not simulated" in r.fw.console_lines[-1]


# -- 2. high-level commander: trajectory definitions ---------------------------------------

@pytest.mark.parametrize("traj_id, result", [(0, 0), (30, 0), (31, 8), (255, 8)])
def test_define_trajectory_takes_31_ids(tmp_path: Path, traj_id: int, result: int) -> None:
    # crtp_commander_high_level.h:49 NUM_TRAJECTORY_DEFINITIONS 31;
    # crtp_commander_high_level.c:815-817 an id at or past it returns ENOEXEC (8)
    r = Rig(tmp_path)
    # [6 define, id, location 1 (memory), type 0 (poly4d), offset u32, n_pieces u8]
    (raw,) = r.send(8, 0, struct.pack("<BBBBIB", 6, traj_id, 1, 0, 0, 1))
    assert raw[1:] == bytes((6, traj_id, 1, result))
    assert (traj_id in r.fw.hlc.definitions) == (result == 0)


# -- 3. lighthouse memory ---------------------------------------------------------------------

def _mem_id(r: Rig, mem_type: int) -> int:
    (raw,) = r.send(4, 0, b"\x01")  # [1] → [1, count]
    for i in range(raw[2]):
        (info,) = r.send(4, 0, bytes((2, i)))  # [2, id] → [2, id, type, size:u32, serial:8]
        if info[3] == mem_type:
            return i
    raise AssertionError(f"no memory of type {mem_type:#x}")


def _mem_info(r: Rig, mem_type: int) -> tuple[int, int]:
    i = _mem_id(r, mem_type)
    (info,) = r.send(4, 0, bytes((2, i)))
    return i, struct.unpack_from("<I", info, 4)[0]


def _mem_read(r: Rig, i: int, addr: int, n: int) -> tuple[int, bytes]:
    # port 4 ch 1 [id, addr:u32, len] → [id, addr:u32, status, data]
    (raw,) = r.send(4, 1, struct.pack("<BIB", i, addr, n))
    return raw[6], raw[7:]


def _mem_write(r: Rig, i: int, addr: int, data: bytes) -> int:
    # port 4 ch 2 [id, addr:u32, data] → [id, addr:u32, status]
    (raw,) = r.send(4, 2, struct.pack("<BI", i, addr) + data)
    return raw[6]


LH_TYPE = 0x14  # MEM_TYPE_LH (mem.h)


def test_lighthouse_memory_has_four_base_stations(tmp_path: Path) -> None:
    r = Rig(tmp_path, deck="lighthouse")
    i, size = _mem_info(r, LH_TYPE)
    # lighthouse_position_est.c:62 getSize = 0x1000 + sizeof(bsCalibration), 4 stations
    # (Kconfig:271-274) of a packed 61-byte lighthouseCalibration_t (lighthouse_types.h:14-18)
    assert size == 0x1000 + 4 * 61 == 4340
    # lighthouse_position_est.c:94-97: a page per station below 0x1000, index < MAX_N_BS
    for bs in range(4):
        assert _mem_read(r, i, bs * 0x100, 8)[0] == 0
        assert _mem_read(r, i, 0x1000 + bs * 0x100, 8)[0] == 0
    assert _mem_read(r, i, 4 * 0x100, 8)[0] != 0
    assert _mem_read(r, i, 0x1000 + 4 * 0x100, 8)[0] != 0
    assert _mem_write(r, i, 4 * 0x100, b"\0") != 0


def test_lighthouse_geometry_record_is_52_bytes(tmp_path: Path) -> None:
    # lighthouse_geometry.h:7-11: packed, but origin and mat are aligned(4), so sizeof is
    # 49 rounded up to 52; the bounds check is inPageAddr + len <= sizeof
    # (lighthouse_position_est.c:97 read, :126 write)
    r = Rig(tmp_path, deck="lighthouse")
    i = _mem_id(r, LH_TYPE)
    # (a read asks for at most 24 bytes: the 6-byte reply header and the data fill 30)
    status, tail = _mem_read(r, i, 0x100 + 28, 24)
    assert status == 0 and len(tail) == 24
    assert tail[20] == 1  # the valid flag at 48 (base station 1 is known at power-on)
    assert _mem_read(r, i, 0x100 + 29, 24)[0] != 0  # one byte past the record
    # a station nothing stored: static storage, all 52 bytes zero (padding included)
    assert _mem_read(r, i, 0x200 + 28, 24) == (0, bytes(24))
    # the padding takes writes, and a write that does not reach the valid flag clears it
    # (lighthouse_position_est.c:131)
    assert _mem_write(r, i, 0x100 + 49, b"\x07\x08\x09") == 0
    assert _mem_read(r, i, 0x100 + 48, 4)[1] == b"\0\x07\x08\x09"
    assert _mem_write(r, i, 0x100 + 50, b"\0\0\0") != 0
    # the calibration record stays packed: 61 bytes (lighthouse_types.h:14-18)
    assert _mem_read(r, i, 0x1000 + 37, 24)[0] == 0
    assert _mem_read(r, i, 0x1000 + 38, 24)[0] != 0


# -- 4. deck memory ---------------------------------------------------------------------------

DECK_MEM_TYPE = 0x19  # MEM_TYPE_DECK_MEM (mem.h)


def test_deck_memory_takes_and_drops_writes_into_its_info_section(tmp_path: Path) -> None:
    # deck_memory.c:327-344 a write into section 0 goes to handleCommandSectionWrite, which
    # skips every byte below COMMAND_BASE_ADR (the info section) and returns true
    # (deck_memory.c:263-283)
    r = Rig(tmp_path, deck="lighthouse")
    i = _mem_id(r, DECK_MEM_TYPE)
    _, before = _mem_read(r, i, 0, 24)
    assert before[0] == 3  # VERSION
    assert _mem_write(r, i, 0, b"\x55" * 20) == 0
    assert _mem_write(r, i, 0x0FF0, b"\x55" * 16) == 0
    assert _mem_read(r, i, 0, 24) == (0, before)  # nothing changed


# -- 5. deck-controller DFU memory ----------------------------------------------------------

DFU_TYPE = 0x20  # MEM_TYPE_DECKCTRL_DFU (mem.h)


def test_deckctrl_dfu_memory_reads_and_writes_below_0x10000(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    i, size = _mem_info(r, DFU_TYPE)
    assert size == 0x18000  # deckctrl_dfu_memory.c:44-50 offset 0x10000 + 0x8000 of flash
    # deckctrl_dfu_memory.c:122-136: version 1, 0 deck controllers, status
    # STATUS_CAN_ENABLE_DFU (nbrOfDeckCtrl() <= 1 and nothing answers in DFU mode, :84-101),
    # every other address below 0x10000 reads 0
    assert _mem_read(r, i, 0, 6) == (0, bytes((1, 0, 2, 0, 0, 0)))
    assert _mem_read(r, i, 2, 2) == (0, bytes((2, 0)))
    assert _mem_read(r, i, 0x100, 24) == (0, bytes(24))
    assert _mem_read(r, i, 0xFFF0, 24) == (0, bytes(24))  # starts below 0x10000: all computed
    # :137-145 the flash window is the deck controller's over I2C: no device, the read fails
    assert _mem_read(r, i, 0x10000, 4)[0] != 0
    assert _mem_read(r, i, 0x18000, 4)[0] != 0
    # :155-181 writes below 0x10000 are accepted, whatever their length or address
    assert _mem_write(r, i, 0, b"\xAA" * 3) == 0
    assert _mem_write(r, i, 0x20, b"\xAA" * 20) == 0
    assert _mem_write(r, i, 3, b"\x01") == 0  # enter DFU: one deck controller or none
    assert _mem_write(r, i, 3, b"\x02") == 0  # enter firmware
    assert _mem_read(r, i, 0, 4) == (0, bytes((1, 0, 2, 0)))  # nothing stored
    # :160-164 both command bits in byte 3: refused, also inside a longer write
    assert _mem_write(r, i, 3, b"\x03") != 0
    assert _mem_write(r, i, 0, b"\0\0\0\x07\0") != 0
    assert _mem_write(r, i, 4, b"\x03") == 0  # not the command byte
    assert _mem_write(r, i, 0x10000, b"\0") != 0  # :182-189 no device for the flash


# -- 6. parameter and log tables ------------------------------------------------------------

def _read_param(r: Rig, name: str, fmt: str) -> int | float:
    (raw,) = r.send(2, 1, struct.pack("<H", r.ident(name)))
    assert raw[3] == 0
    return struct.unpack_from(fmt, raw, 4)[0]


def _toc_names(r: Rig, port: int) -> set[str]:
    (info,) = r.send(port, 0, b"\x03")  # TOC info v2: [3, count:u16, crc:u32]
    count = struct.unpack_from("<H", info, 2)[0]
    names = set()
    for ident in range(count):
        (item,) = r.send(port, 0, struct.pack("<BH", 2, ident))  # [2, id:u16, type, group\0name\0]
        group, name = item[5:].split(b"\0")[:2]
        names.add(f"{group.decode()}.{name.decode()}")
    return names


def test_revision_words_are_the_release_commit(tmp_path: Path) -> None:
    # tools/make/versionTemplate.py:31-35: revision0 = first 8 hex digits of the commit,
    # revision1 the next 4 (version.vtpl:40-41,51,56); 2026.08 is 54f31e243a0b…
    r = Rig(tmp_path)
    assert _read_param(r, "firmware.revision0", "<I") == 0x54F31E24
    assert _read_param(r, "firmware.revision1", "<H") == 0x3A0B


def test_led_ring_effect_count_is_zero_without_the_deck(tmp_path: Path) -> None:
    # ledring12.c:145 static uint32_t neffect (0), set at :1102 in the deck's init only
    r = Rig(tmp_path, deck="flow")
    assert _read_param(r, "ring.neffect", "<I") == 0


def test_default_build_lacks_madgwick_and_dshot_entries(tmp_path: Path) -> None:
    # sensfusion6.c:370-371 beta only with CONFIG_IMU_MADGWICK_QUATERNION (the default is
    # Mahony, Kconfig:152-154); motors.c:1079-1096 m*_rpm only with bidirectional DSHOT (the
    # default ESC protocol is OneShot125, src/modules/src/Kconfig:136-138)
    r = Rig(tmp_path)
    params, logs = _toc_names(r, 2), _toc_names(r, 5)
    assert "sensfusion6.beta" not in params
    assert {"sensfusion6.kp", "sensfusion6.ki", "sensfusion6.baseZacc"} <= params
    assert not {f"motor.m{m}_rpm" for m in range(1, 5)} & logs
    assert {f"motor.m{m}" for m in range(1, 5)} <= logs


# -- 7. the EEPROM's config block at power-on -----------------------------------------------

def _v1(channel: int, speed: int, pitch: float, roll: float, address: int) -> bytes:
    body = struct.pack("<IBBBffBI", 0x43427830, 1, channel, speed, pitch, roll,
                       address >> 32, address & 0xFFFFFFFF)
    return body + bytes((sum(body) & 0xFF,))


DEFAULT_BLOCK = _v1(80, 2, 0.0, 0.0, 0xE7E7E7E7E7)  # config.h:221-223, configblockeeprom.c:80-89


def _config_after_power_on(tmp_path: Path, stored: bytes) -> bytes:
    from cfrl.firmware.eeprom import Eeprom

    Eeprom(tmp_path / "e.json").store_blob("configblock", stored)
    r = Rig(tmp_path)
    status, data = _mem_read(r, _mem_id(r, 0x00), 0, 21)  # MEM_TYPE_EEPROM
    assert status == 0
    return data


def test_config_block_v1_is_kept(tmp_path: Path) -> None:
    block = _v1(42, 1, 0.5, -0.25, 0xE7E7E7E701)
    assert _config_after_power_on(tmp_path, block) == block  # configblockeeprom.c:132-141


def test_config_block_v0_is_upgraded(tmp_path: Path) -> None:
    # configblockeeprom.c:148-162: a v0 block (magic, version 0, channel, speed, two trims,
    # checksum; :47-58) with a good checksum (:219-234) is copied over the default v1 block,
    # which keeps the default address, and written with a new checksum (:236-271)
    body = struct.pack("<IBBBff", 0x43427830, 0, 42, 1, 0.5, -0.25)
    v0 = body + bytes((sum(body) & 0xFF,))
    stored = v0 + b"\xff" * 5  # the rest of the 21 bytes configblockInit reads
    assert _config_after_power_on(tmp_path, stored) == _v1(42, 1, 0.5, -0.25, 0xE7E7E7E7E7)


@pytest.mark.parametrize("case", ["bad checksum", "no magic", "version 2", "bad v0 checksum"])
def test_invalid_config_block_is_replaced_by_the_default(tmp_path: Path, case: str) -> None:
    # configblockeeprom.c:142-146 (checksum), :164-168 (a version past 1, or v0 with bad
    # data); a missing magic leaves cb_ok false too (:132): :179-192 the default is written
    block = bytearray(_v1(42, 1, 0.5, -0.25, 0xE7E7E7E701))
    if case == "bad checksum":
        block[-1] ^= 0xFF
    elif case == "no magic":
        block[0] ^= 0xFF
    elif case == "version 2":
        block[4] = 2
        block[-1] = (block[-1] + 1) & 0xFF
    else:
        block[4] = 0  # v0's checksum is at byte 15: this one does not hold
    assert _config_after_power_on(tmp_path, bytes(block)) == DEFAULT_BLOCK
