"""A NaN or infinite streamed setpoint, sent through real cflib over ``sim://``, is dropped at
decode: it neither takes the commander's slot (whose streaming priority would lock the
high-level commander out) nor reaches the controller, and the next high-level take-off flies.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest
from cflib.crtp.crtpstack import CRTPPacket
from simlink_kit import LogStream, connect, wait_can_fly

NAN = struct.pack("<f", math.nan)
INF = struct.pack("<f", math.inf)

PACKETS = {
    # legacy roll/pitch/yawrate/thrust (port 3): NaN roll, pitch, yaw rate, thrust 10000
    "legacy-nan": (3, 0, NAN * 3 + struct.pack("<H", 10000)),
    "legacy-inf-pitch": (3, 0, struct.pack("<f", 0.0) + INF + struct.pack("<fH", 0.0, 0)),
    # generic position (port 7, type 7) with a NaN x
    "generic-position-nan": (7, 0, b"\x07" + NAN + struct.pack("<fff", 0.0, 0.5, 0.0)),
    # generic hover (type 10) with an infinite z
    "generic-hover-inf": (7, 0, b"\x0a" + struct.pack("<fff", 0.0, 0.0, 0.0) + INF),
}


def _raw(port: int, channel: int, data: bytes) -> CRTPPacket:
    pk = CRTPPacket()
    pk.set_header(port, channel)
    pk.data = data
    return pk


@pytest.mark.timeout(90)
@pytest.mark.parametrize("name", sorted(PACKETS))
def test_a_non_finite_setpoint_is_dropped_and_the_next_takeoff_flies(
        cflib_drivers: None, tmp_path: Path, name: str) -> None:
    scf, _ = connect(f"sim://?eeprom={tmp_path / 'eeprom.json'}", timeout=30.0)
    try:
        cf = scf.cf
        log = LogStream(cf, ("stateEstimate.z", "motor.m1", "motor.m2", "motor.m3", "motor.m4"))
        assert log.wait_for(lambda d: True, timeout=10.0) is not None
        wait_can_fly(cf, timeout=10.0)
        driver = cf.link
        for _ in range(5):
            cf.send_packet(_raw(*PACKETS[name]))
        sent = log.now_ms
        log.wait_ms(200, timeout=10.0)
        # no notify-setpoint-stop: a dropped packet never took the streaming priority
        cf.high_level_commander.takeoff(0.5, 2.0)
        up = log.wait_for(lambda d: d["stateEstimate.z"] > 0.45, timeout=30.0, after_ms=sent)
        assert up is not None, "the high-level take-off after the packet did not reach 0.45 m"
        assert all(up[1][f"motor.m{i}"] > 0 for i in range(1, 5))
        # the controller never saw a NaN: no firmware errors during all this
        assert driver.lateness()["errors"] == 0, driver.board.errors()
        assert driver.board.firmware.setpoints_refused == 5
        cf.high_level_commander.stop()
        log.stop()
    finally:
        scf.close_link()
