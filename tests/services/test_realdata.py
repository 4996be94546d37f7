"""Real flights through the services: import to MCAP, replay, compare-logs, calibrate."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.errors import ConfigError, LogFileError
from cfrl.realdata import head, load_flight, shared_flight
from cfrl.services.logs import compare_logs, log_check, log_export_csv
from cfrl.services.realdata import calibrate, import_log, load_real, replay
from cfrl.services.realdata_mcap import write_flight_log
from cfrl.sim.models import load_named
from cfrl.telemetry.reader import read_flight


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """Both shared flights imported as cfrl logs."""
    d = tmp_path_factory.mktemp("imported")
    out = {}
    for name in ("circle", "helix"):
        rep = import_log(shared_flight(name), out=d / f"{name}.mcap")
        out[name] = (d / f"{name}.mcap", rep)
    return out


SLICE_S = 8.0
"""Replays in the quick tests fly the first 8 s: take-off, hover, the start of the path."""


@pytest.fixture(scope="module")
def replayed(imported, tmp_path_factory):
    """The first SLICE_S of both imported flights replayed on the fast path, with logs, and
    the same slice of the real flight as a log of its own (to compare like with like)."""
    d = tmp_path_factory.mktemp("replayed")
    out = {}
    for name, (path, _) in imported.items():
        real = d / f"{name}-real.mcap"
        write_flight_log(head(load_flight(shared_flight(name)), SLICE_S), real, {"trajectory": name})
        sim = d / f"{name}-sim.mcap"
        out[name] = (real, sim, replay(path, out=sim, fast=True, seconds=SLICE_S))
    return out


@pytest.mark.parametrize("name", ["circle", "helix"])
def test_shared_flight_imports_as_a_cfrl_log(imported, name):
    path, rep = imported[name]
    s = rep.summary
    assert s["format"] == "nanobench" and s["state_source"] == "vicon" and s["trajectory"] == name
    assert log_check(path).summary["ok"]
    log = read_flight(path)
    real = load_flight(shared_flight(name))
    assert log.info["source"].startswith("nanobench:") and log.info["source_sha256"] == real.sha256
    assert log.info["controller_hint"] == "pid"
    # /cf/state is the Vicon truth, at the file's own host times
    assert np.allclose(log.state.pos, real.truth.pos) and np.allclose(log.state.t, real.start_unix + real.t)
    first, last = real.setpoint.window
    sp = [r for r in log.setpoints if r.kind == "position"]
    assert len(sp) == last - first and [r.kind for r in log.setpoints][-1] == "stop"
    assert np.allclose([r.data["yaw"] for r in sp], real.setpoint.yaw[first:last])
    phases = {e.phase: e.t for e in log.events}
    assert phases["trajectory_start"] == pytest.approx(real.start_unix + real.t[first])
    assert phases["trajectory_end"] == pytest.approx(real.start_unix + real.t[last - 1])
    assert {"state", "attitude", "motor", "ctrltarget", "battery"} <= set(log.log_blocks)
    assert log.attachments  # the NanoBench metadata travel with the log


def _same_setpoints_and_compare(imported_path, real_path, sim_path, rep):
    imported, sim = read_flight(imported_path), read_flight(sim_path)
    n = len(sim.setpoints)
    assert n > 500
    assert [(r.t, r.kind, r.data) for r in sim.setpoints] == [(r.t, r.kind, r.data)
                                                              for r in imported.setpoints[:n]]
    assert sim.info["replay_of_sha256"] == imported.info["source_sha256"] and sim.info["model"] == "cf2x"
    # compare-logs judges both on the same window and agrees with the replay's own gap
    comp = compare_logs([real_path, sim_path]).summary["logs"]
    gap = rep.summary["gap"]
    assert comp[0]["judged_s"] == pytest.approx(comp[1]["judged_s"])
    for a in "xyz":
        assert comp[0]["rmse_m"][a] == pytest.approx(gap["real_rmse_m"][a], rel=2e-3)
        assert comp[1]["rmse_m"][a] == pytest.approx(gap["sim_rmse_m"][a], rel=2e-3)
    # like with like: the paths differ by far less than either lags its setpoints
    assert gap["path_rms_3d_m"] < 0.5 * min(gap["real_rmse_3d_m"], gap["sim_rmse_3d_m"])


@pytest.mark.parametrize("name", ["circle", "helix"])
def test_replay_log_has_the_same_setpoints_and_compares(imported, replayed, name):
    real_path, sim_path, rep = replayed[name]
    _same_setpoints_and_compare(imported[name][0], real_path, sim_path, rep)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["circle", "helix"])
def test_full_replay_has_the_same_setpoints_and_compares(imported, tmp_path, name):
    path, _ = imported[name]
    rep = replay(path, out=tmp_path / "sim.mcap", fast=True)
    _same_setpoints_and_compare(path, path, tmp_path / "sim.mcap", rep)


def test_export_then_cfclient_import_round_trips(imported, tmp_path):
    path, _ = imported["circle"]
    log_export_csv(path, tmp_path / "csv")
    back = load_real(tmp_path / "csv")
    real = load_flight(shared_flight("circle"))
    assert back.fmt == "cfclient" and back.truth_source == "estimate"
    assert np.allclose(back.truth.pos, real.estimate.pos)
    assert np.array_equal(back.setpoint.active, real.setpoint.active)
    assert np.allclose(back.setpoint.pos, real.setpoint.pos)
    assert np.allclose(back.setpoint.yaw_rate, real.setpoint.yaw_rate)
    # the heading held comes from the estimate here, from the Vicon there: within a degree
    assert np.max(np.abs(back.setpoint.yaw - real.setpoint.yaw)) < np.radians(1.0)


def test_calibrate_writes_a_model_that_replay_uses(tmp_path, tmp_policies):
    logs = {}
    for name in ("circle", "helix"):
        f = head(load_flight(shared_flight(name)), 5.0)
        logs[name] = tmp_path / f"{name}-5s.mcap"
        write_flight_log(f, logs[name], {"controller_hint": "pid", "trajectory": name})
    rep = calibrate([logs["circle"]], "cf21-takeoff", params=["thrust_map_scale"],
                    holdout=[logs["helix"]], rounds=1, points=4)
    s = rep.summary
    fitted, held = s["fitted"][0], s["held_out"][0]
    assert fitted["after"]["path_rms_3d_m"] < 0.6 * fitted["before"]["path_rms_3d_m"]
    assert held["after"]["path_rms_3d_m"] < held["before"]["path_rms_3d_m"]
    named = load_named("cf21-takeoff")
    assert named.info["fitted"] == s["values"] and named.path == tmp_policies / "models" / "cf21-takeoff.json"
    again = replay(logs["circle"], model="cf21-takeoff", fast=True).summary
    assert again["model"] == "cf21-takeoff"
    assert again["gap"]["path_rms_3d_m"] == pytest.approx(fitted["after"]["path_rms_3d_m"], rel=1e-9)


def test_bad_inputs(imported, tmp_path):
    path, _ = imported["circle"]
    with pytest.raises(ConfigError, match="state must be"):
        import_log(shared_flight("circle"), state="vicon")
    with pytest.raises(ConfigError, match="controller"):
        replay(path, controller="indi", fast=True)
    with pytest.raises(ConfigError, match="unknown model"):
        replay(path, model="nope", fast=True)
    with pytest.raises(LogFileError):
        load_real(tmp_path / "nothing.csv")


@pytest.fixture
def sim_eeprom(tmp_path, monkeypatch):
    """Each simulated Crazyflie keeps its persistent parameters in the test's folder."""
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))


def _link_matches_fast(path, seconds, out):
    link = replay(path, out=out, seconds=seconds)
    fast = replay(path, seconds=seconds, fast=True)
    s = link.summary
    assert s["path"] == "link" and s["uri"].startswith("sim://") and s["controller"] == "pid"
    flight = link.flights[0]
    first, last = flight.setpoint.window
    assert s["setpoints_sent"] == min(last + 1, len(flight.t)) - first
    # timed as recorded on the drone's clock (a busy host slows the simulator; the stream
    # follows it rather than running ahead)
    sent = min(last + 1, len(flight.t)) - 1
    assert s["sent_span_s"] == pytest.approx(flight.t[sent] - flight.t[first], abs=0.05)
    assert s["late_median_ms"] < 10.0, s["late_median_ms"]
    assert s["estimate_error_rms_m"] < 0.02, s["estimate_error_rms_m"]
    # the simulated Crazyflie behind cflib flies what the fast path flies (measured: about
    # 1 cm RMS over the take-off, the lift-off instant being the most sensitive part)
    m = flight.setpoint.active
    d = link.traces["sim"].pos[m] - fast.traces["sim"].pos[m]
    rms = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    assert rms < 0.03, rms
    return link, fast


def test_replay_through_the_simulated_crazyflie(imported, tmp_path, sim_eeprom):
    path, _ = imported["circle"]
    out = tmp_path / "link.mcap"
    link, fast = _link_matches_fast(path, 4.0, out)
    gaps = [r.summary["gap"]["path_rms_3d_m"] for r in (link, fast)]
    assert gaps[0] == pytest.approx(gaps[1], abs=0.02)
    log, real = read_flight(out), read_flight(path)
    n = len(log.setpoints)
    assert n > 150 and [(r.t, r.data) for r in log.setpoints] == [(r.t, r.data) for r in real.setpoints[:n]]
    assert log.info["replay_path"] == "link" and log.info["uri"] == link.summary["uri"]
    with pytest.raises(ConfigError, match="sim://"):
        replay(path, seconds=3.0, uri="radio://0/80/2M/E7E7E7E7E7")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["circle", "helix"])
def test_full_replay_through_the_simulated_crazyflie(imported, tmp_path, sim_eeprom, name):
    path, _ = imported[name]
    _link_matches_fast(path, None, tmp_path / f"{name}-link.mcap")
