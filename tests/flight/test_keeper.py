"""Between streamed phases the drone is held on its last setpoint, whatever the host does.

The firmware's watchdog levels a drone out 500 ms after its last streamed setpoint and stops
its motors at 2000 ms (DESIGN.md, the supervisor; ``cfrl/firmware/supervisor.py``), and
streamed setpoints outrank the high-level commander until a notify-setpoint-stop: a flight that
stops streaming to think before it lands drops the drone from where it held.  Here a real
``sim://`` flight (cflib, the simulated firmware, physics) flies a short step, then its body
keeps the host busy for 3 s before the session lands, as a flight judging its step does: the
simulator's truth must stay at the hold height the whole time and the drone land only when
told.

The keeper's own rules (its limit, a dead link) are checked against a fake commander.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cfrl.control.trajectories import Step
from cfrl.flight.keeper import SetpointKeeper
from cfrl.flight.trajectory import fly
from cfrl.services.flight_run import FlightContext, run_flight

PAUSE_S = 3.0


@pytest.fixture()
def sim_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    (tmp_path / "no-config.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "no-config.toml"))
    return tmp_path


@pytest.mark.timeout(120)
def test_a_flight_that_pauses_before_landing_holds_the_drone_where_it_was(sim_env: Path) -> None:
    step = Step(start=(0.0, 0.0, 0.5), axis=2, size=0.3, t_step=0.5, duration=2.0)
    seen: dict = {}

    def body(ctx: FlightContext) -> dict:
        fly(ctx.session, step, step.duration, "step")
        t0 = time.time()
        time.sleep(PAUSE_S)  # the host busy (judging, importing) before it lands
        seen["pause"] = (t0, time.time())
        seen["kept"] = ctx.session.kept_so_far()
        host, _, vals = ctx.streams.snapshot("truth")
        seen["truth"] = (np.asarray(host), np.asarray(vals))
        return {}

    summary = run_flight(command="test hold", command_line="test hold", uri=None, deck="lighthouse",
                         gains=None, log=str(sim_env / "hold.mcap"), limits=None, progress=None,
                         setpoints="position", rate_hz=50.0, body=body, trajectory="step")
    t0, t1 = seen["pause"]
    host, vals = seen["truth"]
    k = (host > t0 + 0.1) & (host < t1)
    z = vals[k, 2]
    # 10 Hz resends over the pause (a loaded host may delay a few)
    assert seen["kept"] >= 0.5 * PAUSE_S / 0.1, seen["kept"]
    assert len(z) > 50, len(z)
    # held at the step's end, 0.8 m: a drone left to the watchdog is on the floor by 2 s
    assert np.abs(z - 0.8).max() < 0.05, (z.min(), z.max())
    from cfrl.telemetry import read_flight

    log = read_flight(summary["log"])
    assert [e.phase for e in log.events][-2:] == ["landing", "landed"]
    # the log holds what the drone was sent: the held setpoint, resent through the pause
    held = [s for s in log.setpoints if t0 + 0.1 < s.t < t1]
    assert len(held) >= seen["kept"] - 2 and all(abs(s.data["z"] - 0.8) < 1e-6 for s in held), held[:3]
    assert summary["sim_realtime"]["errors"] == 0, summary["sim_realtime"]


@pytest.mark.timeout(120)
def test_resends_before_a_late_hold_still_leave_the_flight_judged_on_the_drones_clock(
        sim_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A host slow to start the hold after the trajectory (here 2.5 s, a long stall of a loaded
    # machine): the keeper resends in between, and the stream must still be found in the
    # drone's record, every setpoint sent after it counted (uncounted, 25 resends put the
    # search past the stream's end and the flight fell back to the host's clock).
    from cfrl.flight.session import FlightSession
    from cfrl.services.fly import fly_step

    stream = FlightSession.stream
    kept_before_hold: list[int] = []

    def late_hold(self, sample, duration_s, label, record_reference=True):  # noqa: ANN001
        if label == "holding":
            time.sleep(2.5)
            kept_before_hold.append(self.kept_so_far())
        return stream(self, sample, duration_s, label, record_reference)

    monkeypatch.setattr(FlightSession, "stream", late_hold)
    s = fly_step(axis="z", size=0.3, deck="lighthouse", settle_s=0.5, duration=1.5).summary
    assert kept_before_hold and kept_before_hold[0] >= 15, kept_before_hold
    assert s["clock"] == "drone", s


class FakeCommander:
    def __init__(self, fail_after: int | None = None) -> None:
        self.sent = 0
        self.landed = threading.Event()
        self.fail_after = fail_after

    def resend(self) -> None:
        if self.fail_after is not None and self.sent >= self.fail_after:
            raise OSError("link gone")
        self.sent += 1

    def land(self) -> None:
        self.landed.set()


def test_the_keeper_lands_the_drone_when_the_host_never_comes_back() -> None:
    c = FakeCommander()
    k = SetpointKeeper(c.resend, c.land, limit_s=0.3, period_s=0.02)
    k.start()
    assert c.landed.wait(5.0)
    k.join(2.0)
    assert not k.is_alive() and k.landed_it and c.sent == k.sent >= 5


def test_the_keeper_stops_on_a_dead_link_and_on_stop() -> None:
    c = FakeCommander(fail_after=3)
    k = SetpointKeeper(c.resend, c.land, limit_s=10.0, period_s=0.01)
    k.start()
    k.join(5.0)
    assert not k.is_alive() and c.sent == 3 and not c.landed.is_set()
    c2 = FakeCommander()
    k2 = SetpointKeeper(c2.resend, c2.land, limit_s=10.0, period_s=0.01)
    k2.start()
    time.sleep(0.1)
    k2.stop()
    n = c2.sent
    time.sleep(0.1)
    assert not k2.is_alive() and c2.sent == n and not c2.landed.is_set()
