"""Flight jobs against the simulated Crazyflie through real cflib (``sim://``), in real time.

Flights are shared between assertions (module-scoped fixtures) and kept short where the
assertion allows; every test has a hard timeout.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from cfrl.config import FlightLimits
from cfrl.errors import ConfigError, PreflightError, SafetyAbort
from cfrl.services.flight_run import FlightResult
from cfrl.services.fly import fly_helix, fly_step
from cfrl.telemetry import read_flight

LIMITS = FlightLimits()


@pytest.fixture(scope="module")
def sim_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Each module's drones read and write their own EEPROM file."""
    root = tmp_path_factory.mktemp("flight")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CFRL_SIM_EEPROM", str(root / "eeprom.json"))
        mp.delenv("CFRL_URI", raising=False)
        mp.setenv("CFRL_CONFIG", str(root / "no-config.toml"))
        (root / "no-config.toml").write_text("")
        yield root


@pytest.fixture(scope="module")
def flow_helix(sim_env: Path) -> FlightResult:
    return fly_helix(deck="flow", log=sim_env / "flow.mcap", plot=sim_env / "flow.png")


@pytest.mark.timeout(150)
def test_flow_deck_helix_shows_its_drift(flow_helix: FlightResult):
    s = flow_helix.summary
    assert s["deck"] == "flow" and s["uri"] == "sim://?deck=flow"
    # The drone tracks its own (drifting) estimate closely ...
    for a in "xyz":
        assert s["rmse_m"][a] < 0.03, s["rmse_m"]
    # ... and the estimator error (estimate minus ground truth) is what the true path pays:
    # centimetres on the Flow deck, where Lighthouse keeps it at millimetres.
    drift = max(s["estimate_error_rmse_m"][a] for a in "xy")
    assert drift > 0.004, s["estimate_error_rmse_m"]
    assert s["truth_rmse_3d_m"] > s["rmse_3d_m"], (s["truth_rmse_3d_m"], s["rmse_3d_m"])
    assert Path(s["plot"]).stat().st_size > 10_000


@pytest.mark.timeout(150)
def test_flow_helix_log_has_the_truth_and_the_drift(flow_helix: FlightResult):
    log = read_flight(flow_helix.summary["log"])
    assert log.complete
    assert {"state", "attitude", "battery", "truth"} <= set(log.log_blocks)
    assert log.info["deck"] == "flow" and log.info["trajectory"] == "helix"
    assert log.metadata["cfrl.result"]["truth_rmse_m.x"] == f"{flow_helix.summary['truth_rmse_m']['x']:.6g}"


@pytest.mark.timeout(120)
def test_step_test_flown(sim_env: Path):
    res = fly_step(axis="z", size=0.5, deck="lighthouse", settle_s=1.0, duration=3.0,
                   log=sim_env / "step.mcap")
    s = res.summary
    from physics_kit import linear_z_step

    from cfrl.control.gains import FIRMWARE_DEFAULTS as G
    from cfrl.model import DEFAULT_MODEL

    # The firmware Mellinger's altitude loop, worked as kp/(m s² + kd s + kp) from its gains
    # (tests/physics_kit.py): 0.56 s rise, no overshoot; the fast simulation gives 0.59 s, 0 %.
    # Through CRTP the step is shaped position setpoints streamed at 50 Hz, timed from when
    # the drone took the step's first one (on its own clock, not the host's), and the
    # estimate carries the Lighthouse noise: measured 0.64–0.66 s and 4–5 % overshoot at load
    # 2 to 12 (the 4 % is not explained yet).  Thrust saturation only slows the climb: the
    # linear rise is a lower bound; allow 30 % above it and 8 % overshoot.
    lin = linear_z_step(G.kp_z, G.kd_z, DEFAULT_MODEL.mass)
    clock = s.get("sim_realtime")
    assert s["clock"] == "drone"
    for key in ("", "truth"):
        m = s[key] if key else s
        assert lin["rise_time_s"] - 0.02 <= m["rise_time_s"] <= 1.3 * lin["rise_time_s"], (key, m, clock)
        assert m["overshoot"] < 0.08 and m["peak"] == pytest.approx(1.0, abs=0.08), (key, m, clock)
    log = read_flight(s["log"])
    assert [e.phase for e in log.events][-2:] == ["landing", "landed"]


@pytest.mark.timeout(60)
def test_deck_mismatch_is_refused(sim_env: Path):
    with pytest.raises(PreflightError, match=r"--deck lighthouse asked for, but the drone at "
                       r"sim://\?deck=flow has no lighthouse deck \(deck.bcLighthouse4 = 0; "
                       r"decks present: flow\)"):
        fly_helix(deck="lighthouse", uri="sim://?deck=flow", duration=2.0)


@pytest.mark.timeout(60)
def test_low_battery_is_refused(sim_env: Path):
    with pytest.raises(PreflightError, match=r"battery 3\.[45]\d V is below the 3.70 V minimum"):
        fly_helix(deck="lighthouse", uri="sim://?deck=lighthouse&vbat=3.5", duration=2.0)


@pytest.mark.timeout(60)
def test_unconverged_estimator_is_refused(sim_env: Path):
    # Without a positioning deck the position variances never settle.
    lim = replace(LIMITS, converge_timeout_s=3.0)
    with pytest.raises(PreflightError, match="the position estimator did not converge within 3 s"):
        fly_helix(deck="none", uri="sim://?deck=none", duration=2.0, limits=lim)


@pytest.mark.timeout(60)
def test_geofence_breach_lands(sim_env: Path):
    # A steady wind pushes the drone past a box drawn just around the helix: it lands.
    lim = replace(LIMITS, geofence_max=(0.34, 1.5, 2.0))
    with pytest.raises(SafetyAbort, match=r"left the geofence \(x = \+0\.3\d m.*; landed"):
        fly_helix(deck="lighthouse", uri="sim://?deck=lighthouse&wind=0.03,0,0", limits=lim,
                  log=sim_env / "geofence.mcap")
    log = read_flight(sim_env / "geofence.mcap")
    phases = [e.phase for e in log.events]
    assert "abort" in phases and phases[-1] == "landed"
    assert log.state.pos[-1, 2] < 0.1


@pytest.mark.timeout(60)
def test_tilt_limit_stops_the_motors(sim_env: Path):
    # A 0.8 m sideways step makes the Mellinger bank hard; a 10° limit cuts the motors.
    lim = replace(LIMITS, max_tilt_deg=10.0)
    with pytest.raises(SafetyAbort, match=r"tilt \d+° exceeds the 10° limit; motors stopped"):
        fly_step(axis="x", size=0.8, deck="lighthouse", settle_s=0.5, duration=2.0, limits=lim,
                 log=sim_env / "tilt.mcap")
    log = read_flight(sim_env / "tilt.mcap")
    assert any(e.phase == "emergency_stop" for e in log.events)
    assert any(c.kind == "stop" for c in log.hl_commands)
    assert math.degrees(abs(log.state.rpy[:, :2]).max()) > 10.0


def test_helix_outside_the_geofence_is_refused_before_connecting():
    lim = replace(LIMITS, geofence_max=(0.2, 1.5, 2.0))
    with pytest.raises(ConfigError, match="the helix leaves the geofence box"):
        fly_helix(deck="lighthouse", uri="udp://127.0.0.1:1", limits=lim)


@pytest.mark.timeout(90)
def test_full_state_setpoints_carry_the_feed_forward(sim_env: Path):
    # cflib's send_full_state_setpoint (CRTP generic type 6) decoded as fullStateDecoder does
    res = fly_helix(deck="lighthouse", setpoints="full_state", gains="firmware", duration=5.0,
                    log=sim_env / "full_state.mcap")
    # judged against what the drone took and when, on its own clock (a busy host that sent
    # late is not the drone's error)
    assert res.summary["clock"] == "drone"
    assert all(v < 0.03 for v in res.summary["rmse_m"].values()), res.summary["rmse_m"]
    log = read_flight(sim_env / "full_state.mcap")
    assert any(s.kind == "full_state" for s in log.setpoints)
