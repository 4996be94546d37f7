"""The step test flown through cflib on ``sim://`` while the simulated drone is starved of CPU.

From 1.3 s into the trajectory (0.3 s after the step, while the drone climbs) the simulated
firmware's ticks are slowed for 0.7 s of wall time, each taking at least 2 ms, so its clock
runs at half the wall clock's pace or less and falls about 0.35 s behind, then catches up: as
a loaded machine starves the drone's thread.  The host streams on time all along, so the
setpoints reach the drone in bursts and the host's intent (trajectory time) runs ahead of the
drone's clock while it climbs.  Tick by tick the physics is the same however fast the host
runs them, so the step must be judged as on an idle host: the firmware Mellinger's altitude
loop worked by hand (tests/physics_kit.py), with tests/services/test_flight.py's bounds.  The
test first checks the starving took hold (the drone's clock fell at least 250 ms behind) and
that no onboard time was skipped during the trajectory (a stall of over a second, which the
drone's clock jumps rather than catching up, would freeze its physics inside the judged
window; on a loaded host one may come after it, when the first flight of a process imports
its analysis, and does not touch the step).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS as G
from cfrl.firmware.firmware import Firmware
from cfrl.flight.session import FlightSession
from cfrl.model import DEFAULT_MODEL
from cfrl.services.fly import fly_helix, fly_step
from cfrl.telemetry.reader import read_flight

AFTER_S = 1.3
FOR_S = 0.7
TICK_S = 0.002


class Starving:
    """When the drone's ticks are slowed (host monotonic times), and how many were."""

    def __init__(self) -> None:
        self.start: float | None = None
        self.armed = True
        """Whether the next trajectory is starved."""
        self.slowed = 0
        self.skips: list[str] = []
        self.skips_at: dict[str, int] = {}

    def active(self) -> bool:
        return self.start is not None and self.start <= time.monotonic() < self.start + FOR_S


@pytest.fixture()
def starving(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Starving]:
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    (tmp_path / "no-config.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "no-config.toml"))
    st = Starving()
    event, advance, record_error = FlightSession.event, Firmware.advance, Firmware.record_error

    def starting(self: FlightSession, phase: str, detail: str = "") -> None:
        if phase == "trajectory_start" and st.armed:
            st.start = time.monotonic() + AFTER_S
        st.skips_at[phase] = len(st.skips)
        event(self, phase, detail)

    def recording(self: Firmware, text: str) -> None:
        if "skipped" in text:
            st.skips.append(text)
        record_error(self, text)

    def slow(self: Firmware, n: int) -> None:
        if n and st.active():
            time.sleep(n * TICK_S)
            st.slowed += n
        advance(self, n)

    monkeypatch.setattr(FlightSession, "event", starting)
    monkeypatch.setattr(Firmware, "advance", slow)
    monkeypatch.setattr(Firmware, "record_error", recording)
    yield st


@pytest.mark.timeout(150)
def test_a_step_flown_while_the_drone_is_starved_is_judged_as_on_an_idle_host(starving: Starving):
    from physics_kit import linear_z_step

    res = fly_step(axis="z", size=0.5, deck="lighthouse", settle_s=1.0, duration=3.0)
    s = res.summary
    clock = s["sim_realtime"]
    assert starving.slowed >= 150, starving.slowed
    assert clock["late_ms_max"] >= 250, clock
    during = starving.skips[starving.skips_at["trajectory_start"]:starving.skips_at["trajectory_end"]]
    assert not during, (during, clock)
    assert s["clock"] == "drone"
    lin = linear_z_step(G.kp_z, G.kd_z, DEFAULT_MODEL.mass)
    for key in ("", "truth"):
        m = s[key] if key else s
        assert lin["rise_time_s"] - 0.02 <= m["rise_time_s"] <= 1.3 * lin["rise_time_s"], (key, m, clock)
        assert m["overshoot"] < 0.08 and m["peak"] == pytest.approx(1.0, abs=0.08), (key, m, clock)


def _worst(s: dict) -> float:
    return max(s["rmse_m"].values())


@pytest.mark.timeout(200)
def test_an_uploaded_helix_flown_while_the_drone_is_starved_tracks_as_on_an_idle_host(
        starving: Starving, tmp_path: Path):
    # Uploaded, the drone's planner evaluates the helix on the drone's own clock: a drone whose
    # ticks were slowed and then caught up flies the same ticks as one on an idle host, so
    # tracks the same helix as well (streamed, the same starving leaves it on stale setpoints
    # and then jumps it: bench/flight_clock.py).
    starving.armed = False
    quiet = fly_helix(deck="lighthouse", duration=4.0, uploaded=True).summary
    assert starving.slowed == 0
    starving.armed = True
    starved = fly_helix(deck="lighthouse", duration=4.0, uploaded=True, log=tmp_path / "up.mcap").summary
    clock = starved["sim_realtime"]
    assert starving.slowed >= 150, starving.slowed
    assert clock["late_ms_max"] >= 250, clock
    during = starving.skips[starving.skips_at["trajectory_start"]:starving.skips_at["trajectory_end"]]
    assert not during, (during, clock)
    assert quiet["clock"] == starved["clock"] == "drone"
    assert _worst(starved) <= _worst(quiet) + 0.002, (quiet["rmse_m"], starved["rmse_m"], clock)
    assert starved["uploaded"]["pieces"] == 8 and starved["uploaded"]["fit_error_m"] < 1e-5
    # off sim:// no journal dates the start: the controller's logged setpoints do.  The
    # firmware's high-level commander evaluates its plan at 100 Hz and the controller holds
    # each setpoint until the next, so they read up to 10 ms late, never early
    for s in (quiet, starved):
        start = s["uploaded"]["start"]
        assert 0 <= start["targets_ms"] - start["journal_ms"] <= 10, start
    # nothing streamed while it flew; the reference recorded where the drone was on its clock
    log = read_flight(tmp_path / "up.mcap")
    at = {e.phase: e.t for e in log.events}
    assert not [sp for sp in log.setpoints if at["trajectory_start"] <= sp.t <= at["trajectory_end"]]
    assert [c.kind for c in log.hl_commands].count("start_trajectory") == 1
    assert log.reference.traj_t.max() == pytest.approx(4.0) and len(log.reference.t) > 100
