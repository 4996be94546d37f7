"""A drone whose power-on self test failed is refused by preflight with one line, before it
arms, instead of timing out on an estimator that never runs.

The drone is the simulated Crazyflie behind ``cfrl sim serve`` (one drone that outlives the
cflib connections), made to fail its self test as crazyflie-firmware 2026.08 does: writing
``system.doAssert`` 1 fails an assert (``system.c`` ``doAssertCallback``), the STM32 resets,
and the next boot's ``cfAssertNormalStartTest`` fails the self test, so
``system.selftestPassed`` reads 0 and ``systemStart`` never comes (``system.c`` ``systemTask``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from served import served_drone

from cfrl.cli.main import run


def _assert_on_the_drone(uri: str) -> None:
    """Through stock cflib: write ``system.doAssert`` 1 (its echo is lost with the reset)."""
    import cflib.crtp
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

    cflib.crtp.init_drivers()
    scf = SyncCrazyflie(uri, cf=Crazyflie())
    opened = threading.Thread(target=scf.open_link, daemon=True)
    opened.start()
    opened.join(20.0)
    assert scf.is_link_open(), f"{uri} did not connect in 20 s"
    try:
        assert int(scf.cf.param.get_value("system.selftestPassed")) == 1  # a healthy drone first
        scf.cf.param.set_value("system.doAssert", 1)
        time.sleep(0.3)
    finally:
        scf.close_link()


@pytest.mark.timeout(120)
def test_a_drone_that_failed_its_self_test_is_refused_before_takeoff(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "empty.toml"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    with served_drone(tmp_path / "eeprom.json", "flow", duration_s=90) as uri:
        _assert_on_the_drone(uri)
        # the reset keeps the drone silent for a while (cfrl.firmware.cfassert.REBOOT_MS); the
        # flight below connects afterwards and reads the parameter fresh
        time.sleep(2.0)
        code = run(["fly", "helix", "--deck", "flow", "--uri", uri])
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert code == 5, err  # PreflightError
        assert len(err) == 1 and "self test" in err[0] and "power-cycle" in err[0], err
