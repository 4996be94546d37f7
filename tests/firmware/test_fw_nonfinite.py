"""Non-finite streamed setpoints, in simulated time: dropped at decode, nothing changed."""

from __future__ import annotations

import math
import struct

import pytest

from cfrl.firmware.commander import (
    PRIORITY_DISABLE,
    LegacyDecoder,
    NonFiniteSetpoint,
    decode_generic,
)

NAN, INF = math.nan, math.inf


@pytest.mark.parametrize("values", [(NAN, 0, 0), (0, INF, 0), (0, 0, -INF)])
def test_a_legacy_packet_with_a_non_finite_angle_leaves_the_thrust_lock_alone(values) -> None:
    dec = LegacyDecoder()
    assert dec.thrust_locked
    with pytest.raises(NonFiniteSetpoint):
        dec.decode(struct.pack("<fffH", *values, 0), PRIORITY_DISABLE)  # thrust 0 would unlock
    assert dec.thrust_locked
    sp = dec.decode(struct.pack("<fffH", 1.0, 2.0, 3.0, 0), PRIORITY_DISABLE)
    assert sp is not None and sp.roll == 1.0 and not dec.thrust_locked


@pytest.mark.parametrize("kind", [1, 2, 5, 7, 8, 9, 10])
@pytest.mark.parametrize("slot", range(4))
def test_a_generic_setpoint_with_a_non_finite_float_is_refused(kind: int, slot: int) -> None:
    values = [0.0, 0.0, 0.5, 0.0]
    assert decode_generic(bytes((kind,)) + struct.pack("<ffff", *values)) is not None
    values[slot] = NAN
    with pytest.raises(NonFiniteSetpoint):
        decode_generic(bytes((kind,)) + struct.pack("<ffff", *values))


def test_a_manual_setpoint_with_a_non_finite_float_is_refused() -> None:
    with pytest.raises(NonFiniteSetpoint):
        decode_generic(bytes((11,)) + struct.pack("<fffHB", INF, 0.0, 0.0, 30000, 0))
