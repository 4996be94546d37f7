"""The legacy commander's yaw modes and the firmware's failed-assert path, on the firmware alone.

Expectations from crazyflie-firmware 2026.08's C:
- ``src/modules/src/crtp_commander_rpyt.c`` ``crtpCommanderRpytDecodeSetpoint`` /
  ``yawModeUpdate`` / ``rotateYaw``: ``yawMode`` 0 (CAREFREE) is ``ASSERT(false)`` at line 109,
  reached only on the yaw-rate path (``stabModeYaw`` rate and ``posSet`` off: the yaw block is
  skipped under ``posSet`` even at zero thrust), whatever the thrust; 1 (PLUSMODE) rotates
  the attitude roll/pitch (not the rates) by +45°; 2 (XMODE, the ``DEFAULT_YAW_MODE`` of
  ``commander.h``) and any other value leave them.
- ``src/utils/src/cfassert.c`` ``assertFail`` / ``cfAssertNormalStartTest`` /
  ``printAssertSnapshotData`` and ``src/modules/src/system.c`` ``systemTask`` /
  ``doAssertCallback`` / ``vApplicationIdleHook``: motors stopped, the STM32 reset, the assert
  printed at the next boot, the self test failed (``system.selftestPassed`` 0, no
  ``systemStart``), ``system.assertInfo`` prints it again, ``system.doAssert`` asserts at
  system.c:438 after its write was queued (and lost).
"""

from __future__ import annotations

import math
import struct

import pytest

from cfrl.firmware.cfassert import REBOOT_MS, FirmwareAssert
from cfrl.firmware.commander import PRIORITY_CRTP, LegacyDecoder, StabMode
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions

RPYT = "src/modules/src/crtp_commander_rpyt.c"


def _rpyt(roll: float, pitch: float, yawrate: float, thrust: int) -> bytes:
    return struct.pack("<fffH", roll, pitch, yawrate, thrust)


def _decoder(unlocked: bool = True, **modes: object) -> LegacyDecoder:
    dec = LegacyDecoder()
    dec.thrust_locked = not unlocked
    for k, v in modes.items():
        setattr(dec.modes, k, v)
    return dec


@pytest.mark.parametrize("thrust", [0, 500, 40000])
def test_carefree_asserts_on_every_yaw_rate_packet(thrust: int) -> None:
    dec = _decoder(unlocked=False, yaw_mode=0)
    with pytest.raises(FirmwareAssert) as err:
        dec.decode(_rpyt(5.0, -3.0, 10.0, thrust), PRIORITY_CRTP)
    assert (err.value.file, err.value.line) == (RPYT, 109)
    # the thrust lock is updated before yawModeUpdate runs
    assert dec.thrust_locked is (thrust != 0)


def test_carefree_does_not_assert_off_the_yaw_rate_path() -> None:
    # stabModeYaw angle: the yaw is absolute, yawModeUpdate is not called
    sp = _decoder(yaw_mode=0, yaw_angle=True).decode(_rpyt(5.0, -3.0, 30.0, 0), PRIORITY_CRTP)
    assert sp is not None and sp.mode_yaw == StabMode.ABS and sp.yaw == 30.0
    assert (sp.roll, sp.pitch) == (5.0, -3.0)
    # posSet with thrust: the whole yaw block is skipped
    sp = _decoder(yaw_mode=0, pos_set=True).decode(_rpyt(1.0, 2.0, 45.0, 500), PRIORITY_CRTP)
    assert sp is not None and sp.pos[:2] == [-2.0, 1.0] and sp.yaw == 45.0
    # posSet with zero thrust: roll/pitch take the attitude path, the yaw block stays skipped
    sp = _decoder(yaw_mode=0, pos_set=True).decode(_rpyt(1.0, 2.0, 45.0, 0), PRIORITY_CRTP)
    assert sp is not None and (sp.roll, sp.pitch) == (1.0, 2.0)
    assert sp.mode_yaw == StabMode.DISABLE and sp.yaw_rate == 0.0


def test_plus_mode_rotates_the_attitude_by_45_degrees() -> None:
    sp = _decoder(yaw_mode=1).decode(_rpyt(10.0, 4.0, 20.0, 30000), PRIORITY_CRTP)
    c = s = math.sqrt(0.5)  # rotateYaw(sp, 45°): roll c - pitch s, pitch c + roll s
    assert sp.roll == pytest.approx(10.0 * c - 4.0 * s, abs=1e-5)
    assert sp.pitch == pytest.approx(4.0 * c + 10.0 * s, abs=1e-5)
    assert sp.yaw_rate == -20.0 and sp.mode_yaw == StabMode.VELOCITY and sp.thrust == 30000.0


def test_plus_mode_leaves_rates_alone_in_rate_mode() -> None:
    # the rotation acts on attitude.roll/pitch, which the rate mode sets to 0
    sp = _decoder(yaw_mode=1, roll_angle=False, pitch_angle=False).decode(
        _rpyt(10.0, 4.0, 0.0, 30000), PRIORITY_CRTP)
    assert (sp.roll_rate, sp.pitch_rate, sp.roll, sp.pitch) == (10.0, 4.0, 0.0, 0.0)
    assert sp.mode_roll == sp.mode_pitch == StabMode.VELOCITY


@pytest.mark.parametrize("mode", [2, 3, 255])
def test_x_mode_and_unknown_values_leave_the_attitude(mode: int) -> None:
    sp = _decoder(yaw_mode=mode).decode(_rpyt(10.0, 4.0, 20.0, 30000), PRIORITY_CRTP)
    assert (sp.roll, sp.pitch, sp.yaw_rate) == (10.0, 4.0, -20.0)


def test_the_default_yaw_mode_is_x_mode() -> None:
    assert LegacyDecoder().modes.yaw_mode == 2
    fw = Firmware(SimOptions(), lambda raw, c: None)
    assert fw.params["flightmode.yawMode"] == 2


class _Drone:
    """A firmware driven by hand: packets in, replies kept."""

    def __init__(self) -> None:
        self.out: list[bytes] = []
        self.fw = Firmware(SimOptions(), lambda raw, c: self.out.append(raw))

    def write(self, name: str, value: int) -> None:
        i = self.fw.params.toc.ids[name]
        self.fw.receive(bytes((0x22,)) + struct.pack("<HB", i, value), "client")

    def read(self, name: str) -> bytes:
        i = self.fw.params.toc.ids[name]
        self.out.clear()
        self.fw.receive(bytes((0x21,)) + struct.pack("<H", i), "client")
        return self.out[-1]

    def console(self) -> str:
        return b"".join(r[1:] for r in self.out if r[0] >> 4 == 0).decode()


def test_carefree_setpoint_stops_the_motors_and_resets_the_stm32() -> None:
    d = _Drone()
    fw = d.fw
    fw.advance(50)
    d.write("flightmode.yawMode", 0)
    fw.pwm = [30000] * 4  # as if flying: assertFail's motorsStop() must act at once
    d.out.clear()
    fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 0), "client")
    assert fw.pwm == [0, 0, 0, 0]
    assert fw.console_lines[-1] == f"SYS: Assert failed {RPYT}:109\n"
    assert d.out == []  # the line was queued, never sent: the reset came first
    # the resetting STM32 answers nothing, not even a ping
    fw.receive(bytes((0xF0,)) + b"ping", "client")
    fw.advance(REBOOT_MS)  # the ticks of the assert's ms and the next REBOOT_MS - 1
    assert d.out == [] and fw.pwm == [0, 0, 0, 0]
    fw.advance(1)
    text = d.console()
    assert "SYS: The system resumed after a failed assert [WARNING]\n" in text
    assert f"SYS: Assert failed at {RPYT}:109\n" in text
    assert text.endswith("SYS: cfAssertNormalStart [FAIL]\n")
    assert text.startswith("SYS: ----------------------------\nSYS: Crazyflie 2.1 is up and running!\n")
    # parameters are back to their defaults; the self test failed
    assert d.read("flightmode.yawMode")[-1] == 2
    assert d.read("system.selftestPassed")[-1] == 0


def test_after_the_assert_the_drone_answers_but_never_flies() -> None:
    d = _Drone()
    fw = d.fw
    d.write("flightmode.yawMode", 0)
    fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 0), "client")
    fw.advance(REBOOT_MS + 10)
    # X mode again (the default): the packets decode, but no stabilizer loop runs them
    fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 0), "client")
    for _ in range(200):
        fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 45000), "client")
        fw.advance(10)
        assert fw.pwm == [0, 0, 0, 0]
    assert fw.truth_pos[2] == pytest.approx(fw.model.collision_half_height, abs=1e-3)
    # the supervisor never ran: it cannot arm, it is not ready to fly
    d.out.clear()
    fw.receive(bytes((0x91, 0x01, 0x01)), "client")
    assert d.out[-1][1:] == bytes((0x81, 0, 0))
    fw.receive(bytes((0x90, 0x0C)), "client")
    assert struct.unpack("<H", d.out[-1][2:4])[0] & (1 << 3) == 0


def test_assert_info_prints_the_snapshot_again_and_clears_itself() -> None:
    d = _Drone()
    fw = d.fw
    d.out.clear()
    d.write("system.assertInfo", 1)
    fw.advance(1)
    assert "SYS: No assert information found\n" in d.console()
    d.write("flightmode.yawMode", 0)
    fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 0), "client")
    fw.advance(REBOOT_MS + 5)
    d.out.clear()
    d.write("system.assertInfo", 1)
    assert d.out[0][0] == 0x22  # echoed first, printed by the idle hook after it
    fw.advance(1)
    assert d.console() == f"SYS: Assert failed at {RPYT}:109\n"
    assert d.read("system.assertInfo")[-1] == 0


def test_do_assert_loses_its_echo_and_reports_system_c() -> None:
    d = _Drone()
    fw = d.fw
    d.out.clear()
    d.write("system.doAssert", 1)
    assert d.out == [] and fw.halted_until_ms is not None
    fw.advance(REBOOT_MS + 1)
    assert "SYS: Assert failed at src/modules/src/system.c:438\n" in d.console()
    assert d.read("system.doAssert")[-1] == 0


def test_a_persisted_value_survives_the_assert_reset(tmp_path) -> None:
    out: list[bytes] = []
    fw = Firmware(SimOptions(eeprom=tmp_path / "e.json"), lambda raw, c: out.append(raw))
    i = fw.params.toc.ids["ctrlMel.kp_xy"]
    fw.receive(bytes((0x22,)) + struct.pack("<Hf", i, 0.7), "c")
    fw.receive(bytes((0x23, 0x03)) + struct.pack("<H", i), "c")  # persistent store
    fw.receive(bytes((0x22,)) + struct.pack("<Hf", i, 0.9), "c")  # RAM only
    j = fw.params.toc.ids["system.doAssert"]
    fw.receive(bytes((0x22,)) + struct.pack("<HB", j, 1), "c")
    fw.advance(REBOOT_MS + 1)
    assert fw.params["ctrlMel.kp_xy"] == pytest.approx(0.7)


def _log_stamps(out: list[bytes]) -> list[int]:
    """Onboard ms of the log data packets (port 5 channel 2: block, 24-bit time, values)."""
    return [int.from_bytes(r[2:5], "little") for r in out if r[0] & 0xF3 == 0x52]


def test_log_blocks_are_forgotten_and_the_log_clock_restarts_at_the_reset() -> None:
    d = _Drone()
    fw = d.fw
    ident = fw.logs.table.toc.ids["motor.m1"]
    create = bytes((0x51, 0x06, 1, 0x02)) + struct.pack("<H", ident)  # v2 create, u16
    start = bytes((0x51, 0x03, 1, 1))  # every 10 ms
    fw.receive(create, "client")
    fw.receive(start, "client")
    for _ in range(20):  # a link that stays up (log.c stops logging after 1 s of silence)
        fw.receive(bytes((0xF0,)), "client")
        fw.advance(100)
    before = _log_stamps(d.out)
    assert before and before[-1] >= 1900
    d.write("flightmode.yawMode", 0)
    fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 0), "client")
    d.out.clear()
    fw.advance(REBOOT_MS + 500)
    assert _log_stamps(d.out) == []  # the block died with the reset
    fw.receive(create, "client")
    fw.receive(start, "client")
    fw.advance(100)
    after = _log_stamps(d.out)
    # xTaskGetTickCount counts from the boot: 500–600 ms, not the 3.5 s since power-on
    assert after and 500 <= after[0] <= after[-1] <= 600


def test_carefree_asserts_again_on_the_failed_drone() -> None:
    # the legacy commander's CRTP callback is not behind systemWaitStart: selecting carefree
    # again on the failed drone resets it again
    d = _Drone()
    fw = d.fw
    for n in (1, 2):
        d.write("flightmode.yawMode", 0)
        fw.receive(bytes((0x30,)) + _rpyt(0, 0, 0, 0), "client")
        assert fw.halted_until_ms is not None
        fw.advance(REBOOT_MS + 1)
        assert fw.halted_until_ms is None and fw.boots_after_assert == n and not fw.started
