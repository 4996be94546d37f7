"""Selecting carefree mode on the simulated Crazyflie, seen through real cflib over ``sim://``.

What a user of crazyflie-firmware 2026.08 gets (the expectation, from its C):
- ``src/modules/src/crtp_commander_rpyt.c`` ``yawModeUpdate``: ``flightmode.yawMode`` 0
  (CAREFREE) is ``ASSERT(false)`` (line 109) on the next legacy roll/pitch/yawrate/thrust packet;
- ``src/utils/src/cfassert.c`` ``assertFail``: motors stopped, the STM32 reset (the nRF51 keeps
  the link: cflib is not told anything), its own "Assert failed" line lost with the transmit
  queue; ``cfAssertNormalStartTest`` at the next boot prints "The system resumed after a failed
  assert [WARNING]" and "Assert failed at <file>:<line>";
- ``src/modules/src/system.c`` ``systemTask``: the self test fails ("cfAssertNormalStart
  [FAIL]", ``system.selftestPassed`` 0) and ``systemStart`` never comes, so the drone answers
  parameters and logs but its motors never spin again; every parameter is back to its default
  (``yawMode`` 2, X mode: ``DEFAULT_YAW_MODE`` of ``commander.h``); log blocks are gone and the
  log clock (``xTaskGetTickCount``) restarts from 0.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

RPYT = "src/modules/src/crtp_commander_rpyt.c"
CLIMB_THRUST = 45000
"""Legacy thrust counts that lift the sim's 27 g drone (hover is about 37500 for the
firmware's 29 g; a thrust command, open loop in z)."""


@pytest.fixture(scope="module", autouse=True)
def _drivers() -> None:
    import cflib.crtp
    from cflib.crtp.udpdriver import UdpDriver

    from cfrl.link import register

    if UdpDriver not in cflib.crtp.CLASSES:
        cflib.crtp.init_drivers()
    register()


@pytest.fixture
def scf(tmp_path: Path) -> Iterator[SyncCrazyflie]:
    scf = SyncCrazyflie(f"sim://?eeprom={tmp_path / 'eeprom.json'}", cf=Crazyflie())
    opened = threading.Thread(target=scf.open_link, daemon=True)
    opened.start()
    opened.join(20.0)  # open_link has no timeout of its own
    assert scf.is_link_open(), "sim:// did not connect in 20 s"
    yield scf
    scf.close_link()


class _Log:
    """A log block whose samples (onboard ms, values) are kept."""

    def __init__(self, cf: Crazyflie, name: str) -> None:
        self.samples: list[tuple[int, dict[str, Any]]] = []
        self.conf = LogConfig(name=name, period_in_ms=10)
        for v in ("simTruth.z", "motor.m1", "motor.m2", "motor.m3", "motor.m4"):
            self.conf.add_variable(v)
        self.conf.data_received_cb.add_callback(lambda ts, d, c: self.samples.append((ts, d)))
        cf.log.add_config(self.conf)
        self.conf.start()

    def wait(self, cond: Any, timeout: float) -> tuple[int, dict[str, Any]] | None:
        deadline = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < deadline:
            for s in self.samples[seen:]:
                if cond(s):
                    return s
            seen = len(self.samples)
            time.sleep(0.01)
        return None


def _read(cf: Crazyflie, name: str) -> str:
    """The value read afresh from the drone (not cflib's cache)."""
    got = threading.Event()
    group, short = name.split(".")
    cf.param.add_update_callback(group=group, name=short, cb=lambda n, v: got.set())
    cf.param.request_param_update(name)
    assert got.wait(5.0), f"no answer to reading {name}"
    return cf.param.get_value(name)


def _stream_until(cf: Crazyflie, thrust: int, done: Any, timeout: float) -> bool:
    """Legacy setpoints every 10 ms until ``done()`` (False after ``timeout`` s of wall time)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        cf.commander.send_setpoint(0.0, 0.0, 0.0, thrust)
        if done():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.timeout(90)
def test_selecting_carefree_in_flight_drops_the_drone_and_it_never_flies_again(scf) -> None:
    cf = scf.cf
    console: list[str] = []
    cf.console.receivedChar.add_callback(console.append)
    lost: list[str] = []
    cf.connection_lost.add_callback(lambda uri, msg: lost.append(msg))
    scf.wait_for_params()

    # fly up in X mode (the default) on legacy setpoints: zero thrust unlocks them
    log = _Log(cf, "before")
    assert log.wait(lambda s: True, 10.0) is not None
    cf.commander.send_setpoint(0.0, 0.0, 0.0, 0)
    assert _stream_until(cf, CLIMB_THRUST, lambda: log.samples[-1][1]["simTruth.z"] > 0.2, 20.0), \
        "the drone did not climb on legacy thrust in X mode"
    assert all(log.samples[-1][1][f"motor.m{i}"] > 0 for i in range(1, 5))

    # select carefree; the next legacy packet asserts
    echoed = threading.Event()
    cf.param.add_update_callback(group="flightmode", name="yawMode", cb=lambda n, v: echoed.set())
    cf.param.set_value("flightmode.yawMode", 0)
    assert _stream_until(cf, CLIMB_THRUST, echoed.is_set, 10.0), "yawMode write not echoed"
    t_echo = time.monotonic()
    text = lambda: "".join(console)  # noqa: E731
    booted = _stream_until(cf, CLIMB_THRUST, lambda: "cfAssertNormalStart [FAIL]" in text(), 20.0)
    assert booted, f"no boot after the assert; console: {text()!r}"
    out = text()
    assert "SYS: The system resumed after a failed assert [WARNING]\n" in out
    assert f"SYS: Assert failed at {RPYT}:109\n" in out
    assert f"SYS: Assert failed {RPYT}" not in out  # assertFail's own line never left the STM32
    # the link stayed up: cflib was told nothing
    assert cf.is_connected() and not lost
    # the old block is gone: nothing after its last sample, however long we wait
    n = len(log.samples)
    time.sleep(0.3)
    assert len(log.samples) == n

    # a fresh boot's parameters: the self test failed, X mode again (cflib's cache says 0)
    assert cf.param.get_value("flightmode.yawMode") == "0"
    assert _read(cf, "system.selftestPassed") == "0"
    assert _read(cf, "flightmode.yawMode") == "2"

    # it fell while the STM32 reset, and full legacy thrust (X mode now, unlocked again)
    # never spins a motor: the stabilizer loop waits for a systemStart() that never comes
    after = _Log(cf, "after")
    first = after.wait(lambda s: True, 10.0)
    assert first is not None
    # the onboard clock restarted at the reset: it cannot be ahead of the wall time since the
    # echo (the simulated clock never runs ahead of the wall clock); it had run over a second
    # (connection, climb) before it
    assert first[0] <= (time.monotonic() - t_echo) * 1000.0 + 10.0
    cf.commander.send_setpoint(0.0, 0.0, 0.0, 0)
    t_end = first[0] + 1000
    assert _stream_until(cf, CLIMB_THRUST, lambda: after.samples[-1][0] >= t_end, 20.0)
    window = [d for ts, d in after.samples if ts >= first[0]]
    assert all(d[f"motor.m{i}"] == 0 for d in window for i in range(1, 5))
    # on the ground: the body's half height is 1–2 cm, the climb had passed 0.2 m
    assert all(d["simTruth.z"] < 0.05 for d in window)
