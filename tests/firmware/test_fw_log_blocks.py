"""The log subsystem over raw CRTP (port 5): blocks, errors and timed data."""

from __future__ import annotations

import errno
import struct

import pytest

from cfrl.firmware.crtp import Packet
from cfrl.firmware.cvalues import FLOAT, UINT8, UINT16
from cfrl.firmware.logs import LogService, LogTable
from cfrl.firmware.toc import TocEntry

VALUES = {"a.f": 1.25, "a.u8": 7, "a.u16": 300, "pm.vbat": 4.0859}


@pytest.fixture
def svc() -> LogService:
    entries = [TocEntry("a", "f", FLOAT, 7), TocEntry("a", "u8", UINT8, 1),
               TocEntry("a", "u16", UINT16, 2), TocEntry("pm", "vbat", FLOAT, 7)]
    return LogService(LogTable(entries, {k: (lambda k=k: VALUES[k]) for k in VALUES}))


def control(svc: LogService, data: bytes, now: int = 0) -> bytes:
    (r,) = svc.handle(Packet(5, 1, data), "client", now)
    return r.data


def op(fetch: int, ident: int) -> bytes:
    return struct.pack("<BH", fetch, ident)


def test_toc_info_reports_limits(svc: LogService) -> None:
    (info,) = svc.handle(Packet(5, 0, b"\x03"), None, 0)
    assert struct.unpack("<BHIBB", info.data) == (3, 4, svc.table.toc.crc, 16, 128)
    (item,) = svc.handle(Packet(5, 0, b"\x02\x03\x00"), None, 0)
    assert item.data == b"\x02\x03\x00\x07pm\0vbat\0"


def test_block_streams_at_its_period_with_onboard_timestamps(svc: LogService) -> None:
    assert control(svc, b"\x06\x01" + op(7, 0) + op(1, 1) + op(8, 3)) == b"\x06\x01\x00"
    assert control(svc, b"\x03\x01\x01", now=100) == b"\x03\x01\x00"  # every 10 ms
    sent = []
    for now in range(100, 160):
        sent += svc.due(now)
    assert len(sent) == 5
    pk, client = sent[0]
    assert client == "client" and pk.port == 5 and pk.channel == 2
    assert pk.data[0] == 1
    ts = pk.data[1] | pk.data[2] << 8 | pk.data[3] << 16
    assert ts == 110
    f, u8, vbat = struct.unpack("<fBe", pk.data[4:])
    assert f == 1.25 and u8 == 7 and vbat == pytest.approx(4.0859, abs=2e-3)
    stamps = [p.data[1] | p.data[2] << 8 for p, _ in sent]
    assert stamps == [110, 120, 130, 140, 150]
    assert control(svc, b"\x04\x01") == b"\x04\x01\x00"
    assert svc.due(170) == []


def test_block_errors_use_codes_cflib_knows(svc: LogService) -> None:
    assert control(svc, b"\x06\x02" + op(7, 0)) == b"\x06\x02\x00"
    assert control(svc, b"\x06\x02" + op(7, 0))[2] == errno.EEXIST
    assert control(svc, b"\x07\x09" + op(7, 0))[2] == errno.ENOENT
    assert control(svc, b"\x06\x03" + op(7, 99))[2] == errno.ENOENT
    assert control(svc, b"\x03\x42\x01")[2] == errno.ENOENT
    assert control(svc, b"\x06\x04" + op(7, 0) * 6 + op(1, 1) * 2)[2] == 0  # 26 bytes
    assert control(svc, b"\x07\x04" + op(1, 1))[2] == errno.E2BIG             # 27 > 26
    assert control(svc, b"\x63\x01")[2] == errno.ENOEXEC
    assert control(svc, b"\x02\x02") == b"\x02\x02\x00"
    assert control(svc, b"\x02\x02")[2] == errno.ENOENT
    assert control(svc, b"\x05") == b"\x05\x00\x00" and svc.blocks == {}


def test_block_and_op_limits(svc: LogService) -> None:
    for b in range(16):
        assert control(svc, bytes((6, b)) + op(1, 1) * 8)[2] == 0
    assert control(svc, b"\x06\x20" + op(1, 1))[2] == errno.ENOMEM
    control(svc, b"\x02\x00")
    control(svc, b"\x06\x00" + op(1, 1) * 8)
    assert control(svc, b"\x07\x00" + op(1, 1))[2] == errno.ENOMEM  # 129th op


def test_single_shot_and_stalled_host(svc: LogService) -> None:
    control(svc, b"\x06\x05" + op(2, 2))
    control(svc, b"\x08\x05\x00\x00", now=50)  # v2 start, period 0: one packet
    assert len(svc.due(50)) == 1 and svc.due(60) == []
    control(svc, b"\x08\x05\x0a\x00", now=100)  # v2 start, 10 ms
    assert len(svc.due(110)) == 1
    # a host that skipped 100 ms gets one fresh packet, then the period again
    assert len(svc.due(210)) == 1 and svc.due(215) == [] and len(svc.due(220)) == 1
