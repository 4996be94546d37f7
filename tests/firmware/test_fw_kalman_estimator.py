"""The simulated drone on the Kalman port: selection, measurements, logs (simulated time)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from cfrl.errors import ConfigError
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.kalman_estimator import tof_std
from cfrl.firmware.options import SimOptions, parse_uri


def _fw(tmp_path: Path, **opts: object) -> Firmware:
    return Firmware(SimOptions(eeprom=tmp_path / "e.json", **opts),  # type: ignore[arg-type]
                    lambda raw, client: None)


def _write(fw: Firmware, name: str, fmt: str, value: float) -> None:
    ident = fw.params.toc.ids[name]
    fw.receive(bytes((2 << 4 | 2,)) + struct.pack("<H", ident) + struct.pack(fmt, value), "me")


def test_uri_options_and_their_bounds():
    o = parse_uri("sim://?estimator=kalman&lh_rate=100&lh_delay_ms=20")
    assert (o.estimator, o.lh_rate, o.lh_delay_ms) == ("kalman", 100.0, 20.0)
    assert parse_uri("sim://?estimator=noise").estimator == "noise"
    for bad in ("estimator=ekf", "lh_rate=0", "lh_rate=1000", "lh_delay_ms=-1", "lh_delay_ms=x"):
        with pytest.raises(ConfigError):
            parse_uri(f"sim://?{bad}")


def test_lighthouse_estimate_converges_and_the_parameter_switches(tmp_path: Path):
    fw = _fw(tmp_path, deck="lighthouse", estimator="kalman", start=(0.3, -0.2))
    est = fw.estimator
    assert est.kalman_active and fw.params["stabilizer.estimator"] == 2
    fw.advance(2000)
    # the filter, started at the origin with 100 m of x-y std dev, is where the body stands
    assert est.est.pos[0] == pytest.approx(fw.truth_pos[0], abs=0.005)
    assert est.est.pos[1] == pytest.approx(fw.truth_pos[1], abs=0.005)
    assert est.est.pos[2] == pytest.approx(fw.truth_pos[2], abs=0.005)
    # estimator_kalman.c: predictions at 100 Hz, the task every 1 ms tick
    assert est.rates[:2] == (1000.0, 100.0)
    logs = fw.logs.table
    var_x = logs.getters[logs.toc.ids["kalman.varX"]]()
    assert 1e-6 <= var_x < 1e-4  # from 100 (the bound on the 1e4 start) down to mm²
    _write(fw, "stabilizer.estimator", "<B", 1)
    assert not est.kalman_active and est.est is est.noise.est
    _write(fw, "stabilizer.estimator", "<B", 2)
    fw.advance(1)
    assert est.kalman_active and est.core is not None
    # kalmanCoreInit again: 100² of x variance, clamped to MAX_COVARIANCE by the first finalise
    assert float(est.core.P[0, 0]) == 100.0 and est.core.last_prediction_ms == fw.now_ms - 1


def test_flow_deck_on_the_floor_holds_still(tmp_path: Path):
    fw = _fw(tmp_path, deck="flow", estimator="kalman")
    fw.advance(5000)
    e = fw.estimator.est
    # zero flow and the ToF's height keep the estimate where the drone stands (acc bias aside)
    assert abs(e.pos[0]) < 0.02 and abs(e.pos[1]) < 0.02
    assert e.pos[2] == pytest.approx(fw.truth_pos[2] - fw.model.collision_half_height, abs=0.01)
    assert max(abs(v) for v in e.vel) < 0.02


def test_noise_option_keeps_the_noise_model(tmp_path: Path):
    fw = _fw(tmp_path, deck="lighthouse", estimator="noise")
    fw.advance(100)
    assert not fw.estimator.kalman_active and fw.estimator.est is fw.estimator.noise.est


def test_zranger2_std_dev():
    # zranger2.c: 2.5 mm at 2.5 m, 0.2 m (plus the base) at 4 m
    assert tof_std(2.5) == pytest.approx(0.005)
    assert tof_std(4.0) == pytest.approx(0.0025 * (1 + 0.2 / 0.0025))
