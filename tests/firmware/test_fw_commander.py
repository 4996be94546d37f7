"""Setpoint decoding (ports 3 and 7) and the commander's priority rule."""

from __future__ import annotations

import struct

import pytest

from cfrl.firmware.commander import (
    PRIORITY_CRTP,
    PRIORITY_HIGHLEVEL,
    Commander,
    FwSetpoint,
    LegacyDecoder,
    StabMode,
    decode_generic,
)


def test_generic_setpoints_decode_as_the_firmware() -> None:
    sp = decode_generic(struct.pack("<Bffff", 7, 1.0, 2.0, 0.5, 90.0))
    assert sp.pos == pytest.approx([1.0, 2.0, 0.5]) and sp.yaw == 90.0
    assert (sp.mode_x, sp.mode_z, sp.mode_yaw) == (StabMode.ABS, StabMode.ABS, StabMode.ABS)
    sp = decode_generic(struct.pack("<Bffff", 8, 0.1, 0.2, 0.3, 10.0))
    assert sp.vel == pytest.approx([0.1, 0.2, 0.3]) and sp.yaw_rate == 10.0
    assert sp.mode_x == sp.mode_z == sp.mode_yaw == StabMode.VELOCITY
    sp = decode_generic(struct.pack("<Bffff", 10, 0.1, -0.2, 5.0, 0.4))
    assert sp.velocity_body and sp.mode_x == StabMode.VELOCITY and sp.mode_z == StabMode.ABS
    assert sp.pos[2] == pytest.approx(0.4) and sp.yaw_rate == 5.0
    legacy = decode_generic(struct.pack("<Bffff", 5, 0.1, -0.2, 5.0, 0.4))
    assert legacy.yaw_rate == -5.0  # the legacy hover type has the inverted yaw rate
    stop = decode_generic(b"\x00")
    assert stop.mode_z == StabMode.DISABLE and stop.thrust == 0.0


def test_malformed_is_ignored_and_unknown_type_is_the_zero_setpoint() -> None:
    assert decode_generic(b"") is None
    assert decode_generic(struct.pack("<Bfff", 7, 1, 2, 3)) is None  # truncated
    assert decode_generic(struct.pack("<Bffff", 7, 1, 2, 3, 4) + b"x") is None
    zero = decode_generic(b"\x63garbage")
    assert zero == FwSetpoint()


def test_legacy_thrust_stays_locked_until_a_zero_thrust_packet() -> None:
    dec = LegacyDecoder()
    sp = dec.decode(struct.pack("<fffH", 1.0, 2.0, 3.0, 40000), PRIORITY_HIGHLEVEL)
    assert sp.thrust == 0.0 and sp.mode_z == StabMode.DISABLE
    dec.decode(struct.pack("<fffH", 0.0, 0.0, 0.0, 0), PRIORITY_HIGHLEVEL)
    sp = dec.decode(struct.pack("<fffH", 1.0, 2.0, 3.0, 40000), PRIORITY_CRTP)
    assert sp.thrust == 40000.0 and sp.roll == 1.0 and sp.pitch == 2.0
    assert sp.mode_roll == StabMode.ABS and sp.yaw_rate == -3.0
    assert dec.decode(b"\x00" * 13, PRIORITY_CRTP) is None


def test_priority_streamed_over_high_level_until_relaxed() -> None:
    c = Commander()
    assert c.set(FwSetpoint(thrust=1.0), PRIORITY_HIGHLEVEL, 10)
    assert c.set(FwSetpoint(thrust=2.0), PRIORITY_CRTP, 20)
    assert not c.set(FwSetpoint(thrust=3.0), PRIORITY_HIGHLEVEL, 30)
    assert c.setpoint.thrust == 2.0 and c.age_ms(530) == 510
    c.relax()
    assert c.set(FwSetpoint(thrust=4.0), PRIORITY_HIGHLEVEL, 40)
    assert c.setpoint.thrust == 4.0


def test_full_state_setpoint_decodes_as_the_firmware() -> None:
    import math

    from cflib.utils.encoding import compress_quaternion

    from cfrl.firmware.commander import StabMode, decode_generic, quat_decompress

    half = math.radians(30.0) / 2
    q = (0.0, 0.0, math.sin(half), math.cos(half))
    assert quat_decompress(compress_quaternion(q)) == pytest.approx(q, abs=2e-3)
    data = struct.pack("<BhhhhhhhhhIhhh", 6, 100, -200, 500, 10, 20, 30, 1, 2, 3,
                       compress_quaternion(q), 1000, 0, -500)
    sp = decode_generic(data)
    assert sp.pos == pytest.approx([0.1, -0.2, 0.5]) and sp.vel == pytest.approx([0.01, 0.02, 0.03])
    assert sp.acc == pytest.approx([0.001, 0.002, 0.003])
    assert sp.yaw == pytest.approx(30.0, abs=0.3)
    # the firmware reads the rates as milliradians/s
    assert sp.roll_rate == pytest.approx(math.degrees(1.0))
    assert sp.yaw_rate == pytest.approx(-math.degrees(0.5))
    assert sp.mode_x == sp.mode_z == sp.mode_quat == StabMode.ABS and sp.mode_yaw == StabMode.DISABLE
    assert decode_generic(data[:-1]) is None
