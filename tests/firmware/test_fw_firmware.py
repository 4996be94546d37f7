"""The whole simulated firmware over raw CRTP, in simulated time (no wall clock)."""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path

import pytest

from cfrl.firmware.firmware import PID_AVAILABLE, Firmware
from cfrl.firmware.options import SimOptions
from cfrl.firmware.supervisor import SupState


class Rig:
    """A firmware with a recording emitter."""

    def __init__(self, tmp_path: Path, **opts: object) -> None:
        self.out: list[tuple[bytes, object]] = []
        self.fw = Firmware(SimOptions(eeprom=tmp_path / "e.json", **opts),  # type: ignore[arg-type]
                           lambda raw, client: self.out.append((raw, client)))

    def send(self, port: int, channel: int, data: bytes) -> list[bytes]:
        n = len(self.out)
        self.fw.receive(bytes((port << 4 | channel,)) + data, "me")
        return [raw for raw, _ in self.out[n:]]

    def param(self, name: str, fmt: str, value: float) -> None:
        ident = self.fw.params.toc.ids[name]
        self.send(2, 2, struct.pack("<H", ident) + struct.pack(fmt, value))

    def run(self, ms: int, every: int = 0, packet: tuple[int, int, bytes] | None = None) -> None:
        for k in range(ms):
            if packet is not None and every and k % every == 0:
                self.send(*packet)
            self.fw.tick()

    @property
    def z(self) -> float:
        return self.fw.truth_pos[2]


def takeoff(h: float, d: float) -> bytes:
    return struct.pack("<BBff?f", 7, 0, h, 0.0, False, d)


def test_the_pid_port_is_importable() -> None:
    # the firmware treats the PID port as optional; this project ships it, so its absence is a
    # failure here (the parametrised flights below would also fail on stabilizer.controller 1)
    assert PID_AVAILABLE


@pytest.mark.timeout(60)
def test_high_level_takeoff_go_to_and_land(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    r.run(300)
    assert r.fw.supervisor.state == SupState.READY_TO_FLY
    assert r.send(8, 0, takeoff(0.5, 2.0)) == [bytes((0x80, 7, 0, 0, 0))]
    r.run(3000)
    assert r.fw.estimator.est.pos[2] == pytest.approx(0.5, abs=0.05)
    assert r.fw.supervisor.state == SupState.FLYING
    r.send(8, 0, struct.pack("<BBBBfffff", 12, 0, 0, 0, 0.4, -0.2, 0.5, 0.0, 2.0))
    r.run(2500)
    assert r.fw.estimator.est.pos[:2] == pytest.approx([0.4, -0.2], abs=0.05)
    r.send(8, 0, struct.pack("<BBff?f", 8, 0, 0.0, 0.0, False, 2.0))
    r.run(2500)
    assert r.z < 0.05 and r.fw.pwm == [0, 0, 0, 0]  # the landing move ends stopped


@pytest.mark.timeout(60)
@pytest.mark.parametrize("controller", [2, 1])  # both always: a failed PID import fails
def test_position_setpoints_fly_and_the_stop_setpoint_cuts_motors(tmp_path: Path,
                                                                  controller: int) -> None:
    r = Rig(tmp_path, deck="lighthouse")
    r.param("stabilizer.controller", "<B", controller)
    assert r.fw.stabilizer.controller == ("mellinger" if controller == 2 else "pid")
    r.run(300)
    pos = (7, 0, struct.pack("<Bffff", 7, 0.3, 0.0, 0.6, 0.0))
    r.run(4000, every=10, packet=pos)
    assert r.fw.truth_pos == pytest.approx([0.3, 0.0, 0.6], abs=0.06)
    assert r.fw.supervisor.is_flying
    r.send(7, 0, b"\x00")
    r.run(5)
    assert r.fw.pwm == [0, 0, 0, 0]


@pytest.mark.timeout(60)
def test_gains_follow_parameter_writes_without_bounds(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    r.param("ctrlMel.kp_xy", "<f", 0.7)
    r.param("ctrlMel.massThrust", "<f", 9e9)  # out of cfrl's bounds: the firmware takes it
    assert r.fw.stabilizer.gains.kp_xy == pytest.approx(0.7)
    assert r.fw.stabilizer.gains.massThrust == pytest.approx(9e9, rel=1e-7)
    # stored values are in force after a reboot
    ident = r.fw.params.toc.ids["ctrlMel.kp_xy"]
    r.send(2, 3, struct.pack("<BH", 3, ident))
    again = Rig(tmp_path)
    assert again.fw.stabilizer.gains.kp_xy == pytest.approx(0.7)
    assert again.fw.stabilizer.gains.massThrust == 132000.0


@pytest.mark.timeout(60)
def test_streamed_setpoints_override_the_high_level_commander_until_notify_stop(
        tmp_path: Path) -> None:
    r = Rig(tmp_path, deck="lighthouse")
    r.param("stabilizer.controller", "<B", 2)
    r.run(300)
    r.send(8, 0, takeoff(0.4, 1.5))
    r.run(2000)
    hold = (7, 0, struct.pack("<Bffff", 7, 0.0, 0.0, 0.8, 0.0))
    r.run(2500, every=10, packet=hold)
    assert r.z == pytest.approx(0.8, abs=0.06)
    assert r.fw.hlc.planner.stopped  # the streamed setpoint made it forget its move
    r.send(7, 1, struct.pack("<BI", 0, 0))
    r.send(8, 0, struct.pack("<BBBBfffff", 12, 0, 0, 0, 0.0, 0.0, 0.3, 0.0, 1.5))
    r.run(2500)
    assert r.z == pytest.approx(0.3, abs=0.05)


@pytest.mark.timeout(60)
def test_a_hard_impact_is_a_crash_that_cuts_the_motors(tmp_path: Path) -> None:
    r = Rig(tmp_path, backend="numpy")  # its rigid floor stops a falling drone in one step
    r.param("supervisor.crashDetectGs", "<f", 3.0)
    r.run(300)
    r.send(8, 0, takeoff(0.8, 1.0))
    r.run(1500)
    # thrust cut in flight: the drone falls and the floor stops it within one physics step
    r.send(3, 0, struct.pack("<fffH", 0, 0, 0, 0))
    r.run(1000, every=10, packet=(3, 0, struct.pack("<fffH", 0, 0, 0, 0)))
    sup = r.fw.supervisor
    assert sup.state == SupState.CRASHED and sup.crashed and sup.info & (1 << 7)
    # motors stay cut even if thrust is asked for again
    r.run(500, every=10, packet=(3, 0, struct.pack("<fffH", 0, 0, 0, 40000)))
    assert r.fw.pwm == [0, 0, 0, 0]
    assert r.send(9, 1, b"\x02") == [b"\x91\x82\x01\x01"]  # recovered: not tumbled now
    r.run(400)
    assert sup.can_fly


@pytest.mark.timeout(60)
@pytest.mark.parametrize("controller", [2, 1])  # both always: a failed PID import fails
def test_garbage_never_crashes_and_the_firmware_keeps_answering(tmp_path: Path,
                                                                controller: int) -> None:
    r = Rig(tmp_path)
    r.param("stabilizer.controller", "<B", controller)
    assert r.fw.stabilizer.controller == ("mellinger" if controller == 2 else "pid")
    r.run(300)
    r.send(8, 0, takeoff(0.5, 1.0))  # the garbage meets a flying drone
    r.run(1200)
    rng = random.Random(1234 + controller)
    specials = [math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0, 2.0]
    for i in range(4000):
        if i % 2:  # anything at all
            raw = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 34)))
        else:  # a plausible header and command with absurd floats
            port = rng.choice([2, 3, 5, 6, 7, 8, 9, 13, 15])
            floats = b"".join(struct.pack("<f", rng.choice(specials)) for _ in range(7))
            raw = bytes(((port << 4) | rng.randrange(4), rng.randrange(16))) + floats
            raw = raw[: rng.randrange(1, 32)]
        r.fw.receive(raw, "fuzz")
        r.fw.tick()
    # every packet was handled or ignored on purpose; a NaN that reached the controller gave
    # zero motors (as the STM32's float-to-int conversion does) instead of an exception
    assert [e for e in r.fw.errors if not e.startswith("controller:")] == []
    assert r.send(0xF, 0, b"ping") == [b"\xf0ping"]
    (info,) = r.send(5, 0, b"\x03")
    assert info[1] == 3


def test_platform_and_link_replies(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    assert r.send(0xD, 1, b"\x00") == [b"\xd1\x00" + struct.pack("<i", 12)]
    (src,) = r.send(0xF, 1, b"\x00")
    assert len(src) == 31 and src[1:19] == b"Bitcraze Crazyflie"
    # a CF2.1 with a Flow deck: EEPROM, trajectory, tester, 1-wire, deck memory, DFU
    assert r.send(4, 0, b"\x01") == [b"\x40\x01\x06"]
    r.run(200)
    (bits,) = r.send(9, 0, b"\x0c")
    assert bits[1] == 0x8C and struct.unpack("<H", bits[2:])[0] & 0b1110 == 0b1110
    assert r.send(9, 1, b"\x01\x01") == [b"\x91\x81\x01\x01"]


def test_logging_stops_when_the_link_goes_quiet(tmp_path: Path) -> None:
    r = Rig(tmp_path)
    z = r.fw.logs.table.toc.ids["stateEstimate.z"]
    assert r.send(5, 1, struct.pack("<BBBH", 6, 1, 7, z)) == [b"\x51\x06\x01\x00"]
    r.send(5, 1, b"\x03\x01\x01")
    r.run(500)
    assert len([raw for raw, _ in r.out if raw[0] == 0x52]) >= 49
    r.run(1000)  # a second without a packet: the link counts as down
    assert r.fw.logs.blocks == {} and not r.fw.link_connected


@pytest.mark.timeout(60)
def test_options_deck_battery_wind_and_backend(tmp_path: Path) -> None:
    calm = Rig(tmp_path, deck="lighthouse", vbat=3.8)
    assert calm.fw.battery.vbat == pytest.approx(3.8, abs=0.03)
    assert calm.fw.params["deck.bcLighthouse4"] == 1 and calm.fw.params["deck.bcFlow2"] == 0
    windy = Rig(tmp_path, deck="lighthouse", wind=(0.03, 0.0, 0.0), backend="numpy")
    for r in (calm, windy):
        r.run(300)
        r.send(8, 0, takeoff(0.5, 1.0))
        r.run(1200)
        xs = []
        for _ in range(10):
            r.run(50)
            xs.append(r.fw.truth_pos[0])
        r.xs = xs  # type: ignore[attr-defined]
    assert max(abs(x) for x in calm.xs) < 0.01  # type: ignore[attr-defined]
    assert max(windy.xs) > 0.02  # type: ignore[attr-defined]  # blown downwind before the integrator catches up
    assert windy.z == pytest.approx(0.5, abs=0.05)
    windy.fw.close()
    blind = Rig(tmp_path, deck="none")
    blind.run(100)
    assert blind.fw.params["deck.bcFlow2"] == 0 and blind.fw.params["stabilizer.estimator"] == 1


def test_motor_power_override_reaches_the_rotors_uncompensated(tmp_policies, tmp_path):
    # motors.c motorsSetRatio: with motorPowerSet.enable = 1 the ratio *is* the parameter (the
    # power distribution's compensated ratio is replaced); without it the 60 g curve applies
    import numpy as np

    from cfrl.control.power import pwm_to_rpm
    from cfrl.firmware.firmware import Firmware
    from cfrl.firmware.options import parse_uri
    from cfrl.model import DEFAULT_MODEL
    from cfrl.sim.aero import AeroOptions
    from cfrl.sim.effects import Effects
    from cfrl.sim.models import save_model

    save_model("comp-fx", DEFAULT_MODEL, AeroOptions(), {}, effects=Effects(battery=True, compensation=True))
    fw = Firmware(parse_uri("sim://?model=comp-fx&vbat=3.8").with_changes(eeprom=tmp_path / "e.json"),
                  lambda *_: None)
    fw.params.set_local("motorPowerSet.enable", 1)
    fw.pwm = [40000, 40000, 40000, 40000]
    fw._step_physics()
    v = fw.battery.vbat
    assert np.allclose(fw.physics.state().rpm[0], pwm_to_rpm(np.full(4, 40000.0 * v / 4.2), DEFAULT_MODEL))
    fw.params.set_local("motorPowerSet.enable", 0)
    fw._step_physics()
    # the compensated ratio: 65535 * volts(t) / V_filtered with t = 40000/65536 * 60 g; the
    # filter has moved 2 ticks of 1 % from 4.2 V towards the battery
    t = 40000 / 65536 * 60
    vf = 4.2
    for _ in range(2):
        vf += 0.01 * (v - vf)
    want = 65535 * (-0.0006239 * t * t + 0.088 * t) / vf * v / 4.2
    assert np.allclose(fw.physics.state().rpm[0], pwm_to_rpm(np.full(4, want), DEFAULT_MODEL), rtol=1e-9)
