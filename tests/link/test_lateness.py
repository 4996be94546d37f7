"""A simulated drone that falls behind real time says so: in the flight's summary (``--json``),
its printed report and as a ``foxglove.Log`` warning in the flight's MCAP."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import cfrl.firmware.realtime as realtime
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions
from cfrl.firmware.realtime import RealtimeLoop


@pytest.fixture()
def sim_env(tmp_path: Path) -> Iterator[Path]:
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
        mp.delenv("CFRL_URI", raising=False)
        mp.setenv("CFRL_CONFIG", str(tmp_path / "none.toml"))
        (tmp_path / "none.toml").write_text("")
        yield tmp_path


@pytest.mark.timeout(90)
def test_a_late_drone_is_reported_in_the_summary_and_the_log(
        sim_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from cfrl.services.fly import fly_step
    from cfrl.telemetry.reader import read_flight

    # every tick counts as late: what a starved host would give, without starving this one
    monkeypatch.setattr(realtime, "LATE_TOLERANCE_MS", -1000)
    res = fly_step(axis="z", size=0.1, deck="lighthouse", settle_s=0.5, duration=1.0,
                   log=sim_env / "late.mcap")
    rt = res.summary["sim_realtime"]
    assert rt["late_ms"] > 1000 and rt["skipped_ms"] >= 0  # (a stalled host may skip some too)
    log = read_flight(sim_env / "late.mcap")
    warnings = [m.data["message"] for m in log.messages if m.kind == "warning"]
    assert any("simulated drone fell behind real time" in w for w in warnings), warnings


def test_a_stall_is_skipped_and_counted_and_the_clock_resumes(tmp_path: Path) -> None:
    fw = Firmware(SimOptions(eeprom=tmp_path / "e.json", backend="numpy"), lambda *_: None)
    loop = RealtimeLoop(fw, max_lag_s=0.2)
    with fw.lock:  # a tick that overruns: the clock cannot advance meanwhile
        loop.start()
        time.sleep(0.6)
    time.sleep(0.3)
    # it stops (is not wedged); how soon its thread runs again on a loaded host is the host's
    assert loop.stop(timeout=10.0)
    # the stall beyond the lag limit was not caught up but skipped, and counted
    # (a gap beyond the 200 ms limit is never worked off: the clock is never that far behind)
    assert loop.skipped_ms >= 300 and loop.late_ms_max <= 200
    assert fw.now_ms > 0  # and the clock went on after the stall
    assert any("skipped" in e for e in fw.errors)
