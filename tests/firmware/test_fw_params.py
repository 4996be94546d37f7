"""The parameter subsystem over raw CRTP (port 2), EEPROM persistence included."""

from __future__ import annotations

import errno
import json
import struct
from pathlib import Path

import pytest

from cfrl.errors import ConfigError
from cfrl.firmware.catalog import param_specs
from cfrl.firmware.crtp import Packet
from cfrl.firmware.eeprom import Eeprom
from cfrl.firmware.params import ParamService, ParamTable


@pytest.fixture
def service(tmp_path: Path) -> ParamService:
    table = ParamTable(param_specs(), Eeprom(tmp_path / "eeprom.json"))
    table.load_eeprom()
    return ParamService(table)


def ask(svc: ParamService, channel: int, data: bytes) -> list[bytes]:
    return [r.data for r in svc.handle(Packet(2, channel, data))]


def ident(svc: ParamService, name: str) -> bytes:
    return struct.pack("<H", svc.table.toc.ids[name])


def test_toc_info_and_items(service: ParamService) -> None:
    (info,) = ask(service, 0, b"\x03")
    cmd, count, crc = struct.unpack("<BHI", info)
    assert cmd == 3 and count == len(service.table.toc) and crc == service.table.toc.crc
    (item,) = ask(service, 0, b"\x02" + ident(service, "ctrlMel.kp_xy"))
    assert item[3] == 0x06 | 0x10 | 0x20  # float, persistent, core
    assert item[4:] == b"ctrlMel\0kp_xy\0"
    assert ask(service, 0, b"\x02\xff\x7f") == [b"\x02"]  # past the end
    assert ask(service, 0, b"") == []


def test_read_write_echo_and_errors(service: ParamService) -> None:
    i = ident(service, "ctrlMel.kp_xy")
    (r,) = ask(service, 1, i)
    assert r[:3] == i + b"\0" and struct.unpack("<f", r[3:])[0] == pytest.approx(0.4)
    assert ask(service, 2, i + struct.pack("<f", 0.55)) == [i + struct.pack("<f", 0.55)]
    assert service.table["ctrlMel.kp_xy"] == pytest.approx(0.55)
    # the firmware accepts what it is sent: no bounds
    ask(service, 2, i + struct.pack("<f", -1e6))
    assert service.table["ctrlMel.kp_xy"] == -1e6
    # unknown id, read-only write, truncated value
    assert ask(service, 1, b"\xff\x7f") == [b"\xff\x7f" + bytes((errno.ENOENT,))]
    ro = ident(service, "deck.bcFlow2")
    assert ask(service, 2, ro + b"\x01") == [] and service.table["deck.bcFlow2"] == 0
    assert ask(service, 2, i + b"\x00") == []
    assert ask(service, 1, b"\x01") == []


def test_write_hooks_run_for_names_and_groups(service: ParamService) -> None:
    seen: list[tuple[str, float]] = []
    service.table.on_write("ctrlMel.*", lambda n, v: seen.append((n, v)))
    service.table.on_write("stabilizer.controller", lambda n, v: seen.append((n, v)))
    ask(service, 2, ident(service, "ctrlMel.kd_z") + struct.pack("<f", 0.5))
    ask(service, 2, ident(service, "stabilizer.controller") + b"\x02")
    assert seen == [("ctrlMel.kd_z", 0.5), ("stabilizer.controller", 2)]


def test_persistent_store_get_state_clear_and_reload(service: ParamService, tmp_path: Path) -> None:
    i = ident(service, "ctrlMel.kp_z")
    assert ask(service, 3, b"\x07" + i) == [b"\x07" + i + b"\x00\x01"]
    assert ask(service, 3, b"\x07" + ident(service, "deck.bcFlow2"))[0][3] == errno.ENOENT
    (state,) = ask(service, 3, b"\x04" + i)
    assert state[3] == 0 and struct.unpack("<f", state[4:])[0] == pytest.approx(1.25)
    ask(service, 2, i + struct.pack("<f", 1.5))
    assert ask(service, 3, b"\x03" + i) == [b"\x03" + i + b"\x00"]
    (state,) = ask(service, 3, b"\x04" + i)
    assert state[3] == 1 and struct.unpack("<ff", state[4:]) == pytest.approx((1.25, 1.5))
    doc = json.loads((tmp_path / "eeprom.json").read_text())
    assert doc["params"]["ctrlMel.kp_z"] == pytest.approx(1.5)
    # a fresh power-on applies the stored value
    fresh = ParamTable(param_specs(), Eeprom(tmp_path / "eeprom.json"))
    fresh.load_eeprom()
    assert fresh["ctrlMel.kp_z"] == pytest.approx(1.5)
    assert ask(service, 3, b"\x05" + i) == [b"\x05" + i + b"\x00"]
    assert ask(service, 3, b"\x05" + i) == [b"\x05" + i + bytes((errno.ENOENT,))]
    assert ask(service, 3, b"\x04" + i)[0][3] == 0
    # a non-persistent parameter cannot be stored
    assert ask(service, 3, b"\x03" + ident(service, "led.bitmask"))[0][3] == errno.ENOENT


def test_default_value_and_set_by_name(service: ParamService) -> None:
    i = ident(service, "hlCommander.vtoff")
    ask(service, 2, i + struct.pack("<f", 0.9))
    (d,) = ask(service, 3, b"\x08" + i)
    assert d[3] == 0 and struct.unpack("<f", d[4:])[0] == pytest.approx(0.5)
    name = b"led\0bitmask\0"
    assert ask(service, 3, b"\x00" + name + b"\x08\x05") == [b"\x00" + name + b"\x00"]
    assert service.table["led.bitmask"] == 5
    assert ask(service, 3, b"\x00" + name + b"\x06\x05")[0][-1] == errno.EINVAL
    assert ask(service, 3, b"\x00nope\0x\0\x08\x01")[0][-1] == errno.ENOENT
    assert ask(service, 3, b"\x00" + b"deck\0bcFlow2\0" + b"\x08\x01")[0][-1] == errno.EACCES
    assert ask(service, 3, b"\x00nozero") == []


def test_corrupt_eeprom_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "e.json"
    path.write_text("{not json")
    table = ParamTable(param_specs(), Eeprom(path))
    with pytest.raises(ConfigError, match="unreadable"):
        table.load_eeprom()
