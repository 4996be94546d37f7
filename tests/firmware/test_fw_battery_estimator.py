"""Battery sag and the deck estimator models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfrl.firmware.battery import STATE_LOW_POWER, Battery, ocv, soc_for
from cfrl.firmware.estimator import DeckEstimator

HOVER_PWM = (37500.0,) * 4


def test_ocv_curve_inverts() -> None:
    for v in (3.5, 3.77, 4.1):
        assert ocv(soc_for(v)) == pytest.approx(v, abs=1e-9)


def test_battery_sags_under_load_and_with_flight_time() -> None:
    b = Battery(4.1)
    rest = b.vbat
    assert rest == pytest.approx(4.1, abs=0.03)
    b.step(HOVER_PWM, 0.01)
    loaded = b.vbat
    assert 0.15 < rest - loaded < 0.45  # a hover load pulls the cell down
    for _ in range(6000):  # one minute of hover
        b.step(HOVER_PWM, 0.01)
    assert b.vbat < loaded - 0.03
    assert b.state == 0 and b.level_percent < 100


def test_battery_reports_low_power_after_five_seconds_under_the_threshold() -> None:
    b = Battery(3.35)
    b.low_voltage = 3.5
    for _ in range(400):
        b.step((0.0,) * 4, 0.01)
    assert b.state == 0
    for _ in range(200):
        b.step((0.0,) * 4, 0.01)
    assert b.state == STATE_LOW_POWER


def test_a_calibrated_model_s_twin_flies_the_fast_paths_battery_law() -> None:
    # nanobench-cf21-fwcal's identified battery (fit to the real flights): at its hover
    # command the twin's pm.vbat is the fast paths' Actuator.battery_model at the same running
    # time, by hand v_rest - r_load * u/65536 - drop_per_s * t: one battery law, sim:// or --fast
    from cfrl.firmware.battery import battery_for
    from cfrl.sim.effects import Actuator
    from cfrl.sim.models import load_named

    named = load_named("nanobench-cf21-fwcal")
    e = named.effects
    b = battery_for(e, 4.1)
    assert b.vbat == 4.1  # at rest, motors off
    u = 56450.0
    act = Actuator([e], 0.001, [named.model])
    for k in range(1, 3001):  # 30 s at the 100 Hz battery step
        b.step((u,) * 4, 0.01)
        if k % 500 == 0:
            fast = float(act.battery_model(np.full((1, 4), u), k * 0.01)[0])
            by_hand = e.v_rest - e.r_load * u / 65536.0 - e.drop_per_s * k * 0.01
            assert b.vbat == pytest.approx(fast, abs=1e-12) and fast == pytest.approx(by_hand, abs=1e-12)
    assert b.vbat == pytest.approx(4.1 - 0.6 * u / 65536.0 - 0.003 * 30.0, abs=1e-9)
    # motors off: no sag, and the discharge clock stops
    b.step((0.0,) * 4, 0.01)
    assert b.vbat == pytest.approx(4.1 - 0.003 * 30.0, abs=1e-9)


def test_the_report_s_cf2x_keeps_the_charge_based_cell() -> None:
    from cfrl.firmware.battery import battery_for
    from cfrl.sim.models import load_named

    b = battery_for(load_named("cf2x").effects, 4.1)
    assert b.law is None and b.vbat == pytest.approx(4.1, abs=0.03)


def fly_line(est: DeckEstimator, seconds: float, speed: float = 0.2) -> list[float]:
    """Fly along x at 0.4 m for ``seconds``; returns estimate − truth in x, per tick.

    The velocity error of each tick is appended to ``est.vel_errors``."""
    dt = 0.001
    quat, omega, acc = [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    x = 0.0
    errors = []
    est.vel_errors = []  # type: ignore[attr-defined]
    for k in range(int(seconds / dt)):
        x += speed * dt
        est.update(k * dt, dt, [x, 0.0, 0.41], [speed, 0.0, 0.0], acc, quat, omega)
        errors.append(est.est.pos[0] - x)
        est.vel_errors.append(est.est.vel[0] - speed)  # type: ignore[attr-defined]
    return errors


def test_lighthouse_is_absolute_with_millimetre_noise() -> None:
    err = np.array(fly_line(DeckEstimator("lighthouse", seed=3, floor_offset=0.01), 10.0))
    assert np.abs(err).max() < 0.01 and np.std(err) < 0.003
    assert abs(err[-1000:].mean()) < 0.003  # no drift


def test_flow_drifts_away_from_the_truth_and_is_rougher() -> None:
    drifts, roughness = [], []
    for seed in range(4):
        flow = DeckEstimator("flow", seed=seed, floor_offset=0.01)
        err = np.array(fly_line(flow, 20.0))
        drifts.append(abs(err[-1]))
        roughness.append(np.std(flow.vel_errors))
        assert flow.est.pos[2] == pytest.approx(0.40, abs=0.01)  # ToF height above the floor
    lh_est = DeckEstimator("lighthouse", seed=0, floor_offset=0.01)
    lh = np.array(fly_line(lh_est, 20.0))
    # 4 m of flight: centimetres of drift (scale error and bias), where Lighthouse stays put
    assert np.median(drifts) > 0.02 and max(drifts) < 0.5
    assert np.median(drifts) > 5 * abs(lh[-1])
    assert min(roughness) > 2 * np.std(lh_est.vel_errors)  # noisier velocity


def test_variances_start_large_and_converge_as_cflib_tests_after_a_reset() -> None:
    for deck in ("flow", "lighthouse"):
        est = DeckEstimator(deck, seed=1, floor_offset=0.01)
        est.reset(0.0, 0.0, 0.0, 0.0)
        history: list[list[float]] = []
        converged_at = None
        for k in range(4000):
            est.update(k / 1000, 0.001, [0, 0, 0.01], [0, 0, 0], [0, 0, 0], [0, 0, 0, 1], [0, 0, 0])
            if k % 100 == 0:  # cflib's example logs every 100 ms and checks the last 10
                history.append(list(est.est.var_vel))
                last = np.array(history[-10:])
                if len(history) >= 10 and (last.max(0) - last.min(0) < 0.001).all():
                    converged_at = k / 1000
                    break
        assert history[0][0] > 0.5, deck
        assert converged_at is not None and 0.9 <= converged_at <= 3.0, deck


def test_without_a_deck_xy_is_never_converged() -> None:
    est = DeckEstimator("none", seed=1, floor_offset=0.01)
    est.update(5.0, 0.001, [1, 0, 0.5], [0, 0, 0], [0, 0, 0], [0, 0, 0, 1], [0, 0, 0])
    a = est.est.var_vel[0]
    est.update(6.0, 0.001, [1, 0, 0.5], [0, 0, 0], [0, 0, 0], [0, 0, 0, 1], [0, 0, 0])
    assert est.est.var_vel[0] - a > 0.001 and est.est.pos[0] == 0.0


def test_imu_readings_are_in_firmware_units() -> None:
    est = DeckEstimator("flow", seed=0, floor_offset=0.01)
    q = [math.sin(0.25), 0.0, 0.0, math.cos(0.25)]  # rolled 0.5 rad
    est.update(0.0, 0.001, [0, 0, 0.5], [0, 0, 0], [0, 0, 0], q, [0.1, 0, 0])
    assert est.sens.gyro[0] == pytest.approx(math.degrees(0.1), abs=1.0)
    assert est.sens.acc[2] == pytest.approx(math.cos(0.5), abs=0.02)  # g along body z
    assert est.sens.acc[1] == pytest.approx(math.sin(0.5), abs=0.02)


def test_an_identified_battery_rests_at_its_own_voltage_unless_the_uri_says() -> None:
    import dataclasses

    from cfrl.firmware.battery import battery_for
    from cfrl.firmware.options import parse_uri
    from cfrl.sim.models import load_named

    e = dataclasses.replace(load_named("nanobench-cf21-fwcal").effects, v_rest=3.95)
    assert parse_uri("sim://").vbat is None
    assert battery_for(e).vbat == 3.95 and battery_for(e, 4.0).vbat == 4.0
    cf2x = load_named("cf2x").effects
    assert battery_for(cf2x).vbat == pytest.approx(4.1, abs=0.03)
    assert battery_for(cf2x, 3.8).vbat == pytest.approx(3.8, abs=0.03)
