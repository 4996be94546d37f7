"""Effects identified from the five real flights, against the firmware's own C.

The firmware's battery compensation (crazyflie-firmware ``motors.c``:
``volts = −0.0006239·t² + 0.088·t`` for t = 60·u/65536 g, ratio 65535·volts/V, then the cap)
applied to the PID's logged thrust command must give the logged motor commands; a thrust
model in the motor voltage P·V must leave less residual than one in P alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.realdata import SHARED_FLIGHTS, judged_window, load_flight, shared_flight
from cfrl.realdata import identify as ident


@pytest.fixture(scope="module")
def five():
    return {n: load_flight(shared_flight(n)) for n in SHARED_FLIGHTS}


def _airborne(f):
    a, b = f.setpoint.window
    m = np.zeros(len(f.t), dtype=bool)
    m[a + 50:b - 50] = True  # half a second in from take-off and touch-down
    return m & (f.truth.pos[:, 2] > f.rest_position()[2] + 0.15)


def test_firmware_curve_round_trip():
    t = np.linspace(0.0, 70.0, 71)
    assert np.allclose(ident.fw_thrust_g(ident.fw_volts(t)), t, atol=1e-6)
    # by hand: 30 g needs −0.0006239·900 + 0.088·30 = 2.07849 V
    assert ident.fw_volts(np.array(30.0)) == pytest.approx(2.078490, abs=1e-6)
    u = np.array([[32768.0] * 4])
    p = ident.logged_from_commanded(u, np.array([3.7]))[0, 0]
    assert p == pytest.approx(65535 * 2.07849 / 3.7, rel=1e-5)


def test_logged_motors_are_the_firmwares_compensated_commands(five):
    # PID flights only (the Mellinger's command is not logged); the circle_fast's low battery
    # (3.1 V) puts its motors at the cap for a tenth of the manoeuvre, which the mean of four
    # capped motors does not undo exactly: it is held to a looser bound
    for name, f in five.items():
        if "trefoil" in name:
            continue
        c = ident.compensation_check(f, judged_window(f).mask)
        bound = 2000.0 if "circle_fast" in name else 300.0
        assert c["rms_compensated"] < bound, (name, c)
        assert c["rms_compensated"] < c["rms_uncompensated"], (name, c)


def test_thrust_follows_the_motor_voltage(five):
    for name, f in five.items():
        m = _airborne(f)
        p = ident.thrust_fit(f, m, "pwm_quadratic")
        v = ident.thrust_fit(f, m, "voltage_quadratic")
        assert v.rms_residual < p.rms_residual, (name, p, v)
        # the PWM-only model's residual follows the battery (more volts, more thrust than it
        # predicts); the voltage model's much less so
        assert p.corr_vbat > 0.4 and abs(v.corr_vbat) < p.corr_vbat, (name, p, v)


def test_drag_and_saturation(five):
    for name, f in five.items():
        m = judged_window(f).mask
        d = ident.drag_fit(f, m)
        # the fits over ten flights: k = 0.33–0.50 s⁻¹
        assert 0.25 < d.k < 0.6 and d.rms_after < d.rms_before, (name, d)
    sat = ident.saturation(five["nanobench_B2_circle_fast_rep2.csv"], judged_window(
        five["nanobench_B2_circle_fast_rep2.csv"]).mask)
    assert 0.03 < sat["any"] < 0.3  # the issue: one motor at 65 535 for 8–28 % of fast flights
    slow = five["nanobench_B2_circle_slow_rep1.csv"]
    assert ident.saturation(slow, judged_window(slow).mask)["any"] == 0.0


def test_the_2025_12_cubic_compensation_also_gives_the_logged_motors(five):
    # the flights' firmware (2025.12.1, their metadata) compensates with the cubic curve; near
    # hover the two curves agree within a few hundred PWM, both far from the uncompensated
    # command (the fast circle, a tenth at the cap, is left out: the cap's mean of four decides)
    for name, f in five.items():
        if "trefoil" in name or "circle_fast" in name:
            continue
        c = ident.compensation_check(f, judged_window(f).mask)
        assert c["rms_compensated_cubic"] < 600.0, (name, c)
        assert c["rms_compensated_cubic"] < c["rms_uncompensated"] / 4, (name, c)


def test_thrust_curve_fit_recovers_a_known_scale(five):
    # motors made from a real flight's own specific thrust through the stand's cubic at k = 0.6
    # per 27 g: the fit must give 0.6 back with R² = 1; the cubic's root taken by numpy, not by
    # the Cardano formula under test
    import dataclasses

    c0, c1, c2, c3 = (-0.02476537915958403, 0.06523793527519485, -0.026792504967750107,
                      0.006776789303971145)
    f = five["nanobench_B5_helix_slow_rep1.csv"]
    m = _airborne(f)
    per_motor = np.clip(ident.specific_thrust(f), 1.0, None) * 0.027 / (4 * 0.6)  # N per motor
    volts = np.array([max(r.real for r in np.roots([c3, c2, c1, c0 - t]) if abs(r.imag) < 1e-9)
                      for t in per_motor])
    motors = np.repeat((65535.0 * volts / f.vbat)[:, None], 4, axis=1)
    fit = ident.thrust_curve_fit(dataclasses.replace(f, motors=motors), m)
    assert fit.k(0.027) == pytest.approx(0.6, rel=1e-6) and fit.r2 == pytest.approx(1.0, abs=1e-9)
    assert fit.lag_s == 0.0


def test_thrust_curve_scale_carries_the_weight_at_hover(five):
    # physics by hand: over a manoeuvre at ≈ 1 g the four rotors carry the weight, so for a 27 g
    # model k ≈ m·g / (4·thrust(v̄)) at the flights' mean logged motor voltage v̄ = P·V/65535;
    # 5 %: tilt (≤ 1 % at the manoeuvres' few degrees) and the four motors' spread about v̄ (the
    # cubic's curvature over ±0.15 V, ≈ 2 %)
    from cfrl.services.realdata import identified_effects
    from cfrl.sim.effects import fw_thrust_curve

    f = five["nanobench_B5_helix_slow_rep1.csv"]
    m = judged_window(f).mask
    eff, per = identified_effects([f], [m], ["battery", "compensation", "thrust_curve"])
    v = float(np.mean(f.motors[m] * f.vbat[m][:, None] / 65535.0))
    by_hand = 0.027 * 9.81 / (4 * float(fw_thrust_curve(np.array(v))))
    assert eff.compensation_curve == "cubic" and eff.battery and eff.compensation
    assert eff.thrust_curve_k == pytest.approx(by_hand, rel=0.05)
    assert per[f.name]["thrust_curve"]["k_per_kg"] * 0.027 == pytest.approx(eff.thrust_curve_k)
