"""A drone whose power-on self test failed is refused by preflight with one line, before it
arms, instead of timing out on an estimator that never runs.

The drone is the simulated Crazyflie behind ``cfrl sim serve`` (one drone that outlives the
cflib connections), made to fail its self test as crazyflie-firmware 2026.08 does: writing
``system.doAssert`` 1 fails an assert (``system.c`` ``doAssertCallback``), the STM32 resets,
and the next boot's ``cfAssertNormalStartTest`` fails the self test, so
``system.selftestPassed`` reads 0 and ``systemStart`` never comes (``system.c`` ``systemTask``).
"""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path

import pytest
from served import served_drone

from cfrl.cli.main import run


def _connect(uri: str, timeout_s: float):
    """A stock cflib SyncCrazyflie opened on ``uri``, or None when it did not open in time."""
    import cflib.crtp
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

    cflib.crtp.init_drivers()
    scf = SyncCrazyflie(uri, cf=Crazyflie())

    def open_link() -> None:
        with contextlib.suppress(Exception):  # a silent drone: cflib gives up, we try again
            scf.open_link()

    opened = threading.Thread(target=open_link, daemon=True)
    opened.start()
    opened.join(timeout_s)
    return scf if scf.is_link_open() else None


def _assert_on_the_drone(uri: str) -> None:
    """Through stock cflib: write ``system.doAssert`` 1 (its echo is lost with the reset)."""
    scf = _connect(uri, 20.0)
    assert scf is not None, f"{uri} did not connect in 20 s"
    try:
        assert int(scf.cf.param.get_value("system.selftestPassed")) == 1  # a healthy drone first
        scf.cf.param.set_value("system.doAssert", 1)
        time.sleep(0.3)
    finally:
        scf.close_link()


def _wait_for_the_reboot(uri: str, deadline_s: float = 60.0) -> None:
    """Until a fresh cflib connection reads the next boot's ``system.selftestPassed`` 0: the
    reset keeps the drone silent for ``REBOOT_MS`` on its own clock, which a loaded host may
    run behind the wall clock, so no fixed sleep is long enough."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        scf = _connect(uri, 10.0)
        if scf is not None:
            try:
                if int(scf.cf.param.get_value("system.selftestPassed")) == 0:
                    return
            finally:
                scf.close_link()
        time.sleep(0.2)
    raise AssertionError(f"{uri}: no boot with a failed self test within {deadline_s:g} s")


@pytest.mark.timeout(120)
def test_a_drone_that_failed_its_self_test_is_refused_before_takeoff(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "empty.toml"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    with served_drone(tmp_path / "eeprom.json", "flow", duration_s=90) as uri:
        _assert_on_the_drone(uri)
        # the flight below connects to the rebooted drone and reads the parameter fresh
        _wait_for_the_reboot(uri)
        code = run(["fly", "helix", "--deck", "flow", "--uri", uri])
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert code == 5, err  # PreflightError
        assert len(err) == 1 and "self test" in err[0] and "power-cycle" in err[0], err
