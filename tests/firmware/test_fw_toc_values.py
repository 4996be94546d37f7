"""CRTP packets, C value conversions and TOCs."""

from __future__ import annotations

import math

import pytest

from cfrl.firmware.catalog import log_entries, param_specs
from cfrl.firmware.crtp import Packet
from cfrl.firmware.cvalues import FLOAT, FP16, INT8, INT16, UINT8, UINT16
from cfrl.firmware.toc import Toc, TocEntry


def test_packet_parse_ignores_reserved_bits_and_rejects_oversize() -> None:
    pk = Packet.parse(bytes((0x5C | 0x01,)) + b"\x03")
    assert pk == Packet(port=5, channel=1, data=b"\x03")
    assert pk.to_bytes() == b"\x51\x03"
    assert Packet.parse(b"") is None
    assert Packet.parse(bytes(32)) is None
    assert Packet.parse(bytes(31)) is not None


def test_c_conversions_follow_c() -> None:
    assert UINT8.convert(3.9) == 3          # float → int truncates
    assert INT8.convert(-3.9) == -3
    assert UINT8.convert(1e9) == 255        # saturates (C leaves it undefined)
    assert UINT8.convert(256) == 0          # int → narrower int wraps
    assert INT16.convert(40000) == 40000 - 65536
    assert UINT16.convert(math.nan) == 0
    assert FLOAT.convert(0.1) == pytest.approx(0.1, rel=1e-7) and FLOAT.convert(0.1) != 0.1
    assert FP16.convert(4.0859) == pytest.approx(4.0859, abs=2e-3)
    assert FP16.convert(1e6) == math.inf    # FP16 overflows to infinity instead of raising
    assert FP16.unpack(FP16.pack(1e6)) == math.inf


def test_toc_crc_is_content_based_and_differs_between_log_and_param() -> None:
    entries = [TocEntry("g", "a", FLOAT, 7), TocEntry("g", "b", UINT8, 1)]
    a = Toc("log", entries)
    assert a.crc == Toc("log", list(entries)).crc
    assert a.crc != Toc("param", entries).crc
    assert a.crc != Toc("log", entries[::-1]).crc
    assert a.item_payload(1) == b"\x01g\0b\0"
    assert a.get(2) is None and a.get(-1) is None


def test_toc_refuses_names_too_long_for_crtp_and_duplicates() -> None:
    with pytest.raises(ValueError, match="too long"):
        Toc("log", [TocEntry("averyverylonggroup", "averylongname", FLOAT, 7)])
    with pytest.raises(ValueError, match="twice"):
        Toc("log", [TocEntry("g", "a", FLOAT, 7), TocEntry("g", "a", FLOAT, 7)])


def test_catalog_has_the_firmware_groups_programs_read() -> None:
    params = {s.entry.full_name: s for s in param_specs()}
    logs = {e.full_name for e in log_entries()}
    for name in ("ctrlMel.kp_xy", "stabilizer.controller", "stabilizer.estimator", "deck.bcFlow2",
                 "deck.bcLighthouse4", "kalman.resetEstimation", "commander.enHighLevel",
                 "pid_attitude.pitch_kd", "ring.effect", "led.bitmask", "cpu.flash"):
        assert name in params, name
    assert params["ctrlMel.massThrust"].default == 132000.0
    assert params["ctrlMel.kp_xy"].persistent and params["ring.effect"].persistent
    assert params["deck.bcFlow2"].readonly and params["deck.bcFlow2"].entry.type_byte & 0x40
    for name in ("stateEstimate.x", "stateEstimate.pitch", "gyro.x", "pm.vbat", "pm.state",
                 "kalman.varPX", "kalman.varPZ", "motor.m1", "motor.m4", "ctrlMel.cmd_thrust",
                 "stabilizer.roll", "simTruth.x", "simTruth.z"):
        assert name in logs, name
    Toc("param", [s.entry for s in params.values()])  # all names fit, none twice
