"""The effects between controller and rotors: the firmware's compensation by hand, the cap,
the battery, trim and drag, the model file's effects table, and the population."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cfrl.errors import ArtifactError
from cfrl.model import DEFAULT_MODEL
from cfrl.sim.aero import AeroOptions
from cfrl.sim.effects import Actuator, Effects, compensate, drag_force
from cfrl.sim.models import load_named, save_model
from cfrl.sim.population import Spread, sample


def test_compensation_as_the_firmware_computes_it():
    # motors.c: t = u/65536·60 g; volts = −0.0006239·t² + 0.088·t; ratio = 65535·volts/V
    u = np.array([[32768.0, 32768.0, 0.0, 16384.0]])
    p = compensate(u, np.array([3.7]))
    t = np.array([30.0, 30.0, 0.0, 15.0])
    want = 65535 * (-0.0006239 * t**2 + 0.088 * t) / 3.7
    assert np.allclose(p[0], want, rtol=1e-9)
    # powerDistributionCap: the highest over 65535 lowers all four by its excess
    hi = compensate(np.array([[65000.0, 60000.0, 50000.0, 40000.0]]), np.array([3.0]))
    raw = 65535 * (-0.0006239 * (np.array([65000, 60000, 50000, 40000]) / 65536 * 60) ** 2
                   + 0.088 * np.array([65000, 60000, 50000, 40000]) / 65536 * 60) / 3.0
    assert hi[0, 0] == pytest.approx(65535.0) and np.allclose(hi[0], raw - (raw[0] - 65535.0))


def test_battery_trim_and_drag():
    e = Effects(battery=True, motor_trim=(1.0, 0.9, 1.0, 1.1))
    act = Actuator([e], 0.001)
    ratio, seen = act.step(np.array([[40000.0] * 4]), np.array([3.5]))
    # no compensation: the ratio is the command; the rotors see it at 3.5 V of the map's 4.2 V
    assert np.allclose(ratio, 40000.0) and np.allclose(seen[0], 40000.0 * 3.5 / 4.2 * np.array(e.motor_trim))
    # the firmware's filter: 0.01 per 1 kHz tick from 4.2 V
    assert act.v_filtered[0] == pytest.approx(4.2 + 0.01 * (3.5 - 4.2))
    f = drag_force(np.array([[1.0, -2.0, 0.0]]), 0.03, np.array([0.4]))
    assert np.allclose(f, [[-0.012, 0.024, 0.0]])  # the issue: ≈ 10–13 mN at 1 m/s


def test_effects_table_in_the_model_file(tmp_policies):
    e = Effects(battery=True, compensation=True, drag_k=0.4)
    path = save_model("fx", DEFAULT_MODEL.replace(pwm2rpm_scale=0.25), AeroOptions(), {}, effects=e)
    assert load_named("fx").effects == e
    doc = json.loads(path.read_text())
    doc["effects"]["drag_k"] = 0.0
    path.write_text(json.dumps(doc))
    with pytest.raises(ArtifactError, match="effects"):
        load_named("fx")
    save_model("plain", DEFAULT_MODEL, AeroOptions(), {})
    assert "effects" not in json.loads((tmp_policies / "models" / "plain.json").read_text())


def test_population_around_a_model():
    e = Effects(battery=True, drag_k=0.4)
    sp = Spread()
    pop = sample(DEFAULT_MODEL, e, 50, seed=3, spread=sp)
    assert pop.models[0] == DEFAULT_MODEL and pop.effects[0] == e
    again = sample(DEFAULT_MODEL, e, 50, seed=3, spread=sp)
    assert again.models == pop.models and again.effects == pop.effects
    mass = np.array([m.mass for m in pop.models]) / DEFAULT_MODEL.mass
    k = np.array([x.drag_k for x in pop.effects]) / 0.4
    assert np.all(np.abs(mass - 1) <= sp.mass) and np.all(np.abs(k - 1) <= sp.drag) and mass.std() > 0
    assert all(sp.v_rest_lo <= x.v_rest <= sp.v_rest_hi for x in pop.effects[1:])
    flat = sample(DEFAULT_MODEL, e, 5, randomize=False)
    assert all(m == DEFAULT_MODEL for m in flat.models)


def test_the_simulated_crazyflie_flies_the_models_effects(tmp_policies, tmp_path):
    # the link replay's drone: the same actuator between its power distribution and rotors
    from cfrl.control.power import pwm_to_rpm
    from cfrl.firmware.firmware import Firmware
    from cfrl.firmware.options import parse_uri

    e = Effects(battery=True, drag_k=0.4)
    save_model("fx-link", DEFAULT_MODEL, AeroOptions(), {}, effects=e)
    fw = Firmware(parse_uri("sim://?model=fx-link&vbat=3.9").with_changes(eeprom=tmp_path / "e.json"),
                  lambda *_: None)
    fw.pwm = [40000, 40000, 40000, 40000]
    fw.truth_vel = [1.0, 0.0, 0.0]
    fw._step_physics()
    v = fw.battery.vbat
    assert np.allclose(fw.physics.state().rpm[0], pwm_to_rpm(np.full(4, 40000.0 * v / 4.2), DEFAULT_MODEL))
    assert fw.physics.external_force[0, 0] == pytest.approx(-DEFAULT_MODEL.mass * 0.4)


# crazyflie-firmware 2025.12.1 platform_defaults_cf2.h, CONFIG_CRAZYFLIE_21_PLUS (the default)
C21 = (-0.02476537915958403, 0.06523793527519485, -0.026792504967750107, 0.006776789303971145)


def _root(thrust_n: float) -> float:
    # the motor voltage of the thrust-stand cubic c0 + c1 v + c2 v² + c3 v³ = T, by numpy's roots
    c0, c1, c2, c3 = C21
    r = np.roots([c3, c2, c1, c0 - thrust_n])
    return float(r[np.abs(r.imag) < 1e-9].real.max())


def test_cubic_compensation_as_the_firmware_2025_12_computes_it():
    from cfrl.sim.effects import compensate

    # motors.c 2025.12: thrust = u/65535·THRUST_MAX (0.12 N); 0 below THRUST_MIN; ratio = 65535·v/V
    u = np.array([[32768.0, 50000.0, 0.0, 5000.0]])
    p = compensate(u, np.array([3.7]), "cubic")
    want = [65535 * _root(32768 / 65535 * 0.12) / 3.7, 65535 * _root(50000 / 65535 * 0.12) / 3.7, 0.0, 0.0]
    assert np.allclose(p[0], want, rtol=1e-9)  # 5000 → 9.2 mN, under THRUST_MIN 12.8 mN: off
    # below 2 V the 2025.12 code writes 0 (the older one passed the command through)
    assert np.all(compensate(np.array([[30000.0] * 4]), np.array([1.9]), "cubic") == 0.0)
    # full command: 0.12 N needs 3.08 V, above a 3.0 V battery: capped at 65535, the rest lowered alike
    hi = compensate(np.array([[65535.0, 60000.0, 50000.0, 40000.0]]), np.array([3.0]), "cubic")
    raw = np.array([65535 * _root(x / 65535 * 0.12) / 3.0 for x in (65535.0, 60000.0, 50000.0, 40000.0)])
    assert _root(0.12) == pytest.approx(3.08, abs=0.01)
    assert hi[0, 0] == pytest.approx(65535.0) and np.allclose(hi[0], raw - (raw[0] - 65535.0))
    # per drone: one quadratic, one cubic
    two = compensate(np.array([[32768.0] * 4, [32768.0] * 4]), np.array([3.7, 3.7]),
                     np.array(["quadratic", "cubic"]))
    assert np.allclose(two[0], compensate(np.array([[32768.0] * 4]), np.array([3.7]))[0])
    assert np.allclose(two[1], want[0])


def _rotor_thrust(pwm: np.ndarray) -> np.ndarray:
    from cfrl.control.power import pwm_to_rpm

    return DEFAULT_MODEL.kf * pwm_to_rpm(pwm, DEFAULT_MODEL) ** 2


@pytest.mark.parametrize("vbat", [3.3, 3.7, 4.1])
def test_thrust_curve_with_cubic_compensation_is_linear_in_the_command(vbat):
    # the firmware's intent (motors.c 2025.12): compensation inverts the stand's curve, so a rotor
    # that follows k × that curve gives k·u/65535·0.12 N whatever the battery (below the cap)
    e = Effects(battery=True, compensation=True, compensation_curve="cubic", thrust_curve_k=0.6)
    act = Actuator([e], 0.001, [DEFAULT_MODEL])
    u = np.array([[20000.0, 30000.0, 40000.0, 45000.0]])
    for _ in range(3000):  # the 1 kHz filter from 4.2 V: 0.99^3000 ≈ 1e-13 of the step left
        ratio, seen = act.step(u, np.array([vbat]))
    assert np.allclose(_rotor_thrust(seen)[0], 0.6 * u[0] / 65535 * 0.12, rtol=1e-9)


def test_thrust_curve_follows_the_stand_and_needs_the_airframe():
    from cfrl.errors import ConfigError

    e = Effects(thrust_curve_k=0.5)
    act = Actuator([e], 0.001, [DEFAULT_MODEL])
    _, seen = act.step(np.array([[30000.0, 40000.0, 50000.0, 0.0]]), np.array([3.7]))
    c0, c1, c2, c3 = C21
    v = np.array([30000.0, 40000.0, 50000.0]) / 65535 * 4.2  # no battery effect: the map's 4.2 V
    assert np.allclose(_rotor_thrust(seen)[0, :3], 0.5 * (c0 + c1 * v + c2 * v**2 + c3 * v**3), rtol=1e-9)
    assert seen[0, 3] == 0.0  # a stopped motor stays stopped
    with pytest.raises(ConfigError, match="airframe"):
        Actuator([e], 0.001)
    with pytest.raises(ValueError, match="compensation_curve"):
        Effects(compensation_curve="linear")


def test_later_fields_keep_older_model_files_sha256():
    from cfrl.sim.models import effects_sha256

    # a model file written before compensation_curve/thrust_curve_k existed hashes as it did
    old = {"battery": True, "compensation": True, "drag_k": 0.4, "motor_trim": [1.0] * 4,
           "v_ref": 4.2, "v_rest": 4.1, "r_load": 0.6, "drop_per_s": 0.003}
    e = Effects.from_dict(old)
    assert e.to_dict() == old
    assert effects_sha256(e) == effects_sha256(Effects(battery=True, compensation=True, drag_k=0.4))
    new = Effects(compensation=True, compensation_curve="cubic", thrust_curve_k=0.6)
    assert Effects.from_dict(new.to_dict()) == new


def test_the_simulated_crazyflie_flies_the_thrust_curve(tmp_policies, tmp_path):
    # the link replay's drone: the same actuator, given its airframe, as the fast path
    from cfrl.firmware.firmware import Firmware
    from cfrl.firmware.options import parse_uri

    e = Effects(battery=True, compensation=True, compensation_curve="cubic", thrust_curve_k=0.6)
    save_model("fx-curve", DEFAULT_MODEL, AeroOptions(), {}, effects=e)
    fw = Firmware(parse_uri("sim://?model=fx-curve&vbat=3.9").with_changes(eeprom=tmp_path / "e.json"),
                  lambda *_: None)
    fw.pwm = [40000, 40000, 40000, 40000]
    fw._step_physics()
    v = fw.battery.vbat
    vf = 4.2 + 0.01 * (v - 4.2)  # one 1 kHz tick of the firmware's filter from 4.2 V
    ratio = 65535 * _root(40000 / 65535 * 0.12) / vf
    c0, c1, c2, c3 = C21
    vm = ratio * v / 65535
    want = 0.6 * (c0 + c1 * vm + c2 * vm**2 + c3 * vm**3)
    rpm = fw.physics.state().rpm[0]
    assert np.allclose(DEFAULT_MODEL.kf * rpm**2, want, rtol=1e-9)


@pytest.mark.parametrize("name", ["nanobench-cf21-fwcal", "nanobench-cf21-fw", "nanobench-cf21-id"])
def test_one_drone_path_gives_the_batched_doubles(name):
    """The simulated firmware runs ``Actuator.step_one`` (plain floats) every tick; a population
    runs the batched arrays.  The same drone must get the same doubles from both, bit for bit,
    at the edges too: stopped and negative commands, the cap, a battery under 2 V, a NaN."""
    named = load_named(name)
    trimmed = Effects(battery=True, motor_trim=(1.0, 0.9, 1.05, 1.0))
    effs = [named.effects, Effects(compensation=True), trimmed]
    rng = np.random.default_rng(7)
    for e in effs:
        one = Actuator([e], 0.001, [named.model])
        two = Actuator([e, e], 0.001, [named.model, named.model])
        for i in range(3000):
            u = rng.uniform(-5000.0, 90000.0, 4)
            u[i % 4] = 0.0 if i % 3 == 0 else u[i % 4]
            if i % 97 == 0:
                u[1] = np.nan
            v = float(rng.uniform(1.5, 4.3)) if i % 5 else 4.0
            r1, s1 = one.step_one(u.tolist(), v)
            r2, s2 = two._step_batch(np.array([u, u]), np.array([v, v]))
            assert np.array_equal(np.array(r1), r2[0], equal_nan=True), (e, u, v)
            assert np.array_equal(np.array(s1), s2[0], equal_nan=True), (e, u, v)
            assert one.v_filtered[0] == two.v_filtered[0]


def test_a_few_drones_stepped_row_by_row_give_the_batched_doubles():
    """Up to ``ROW_PATH_MAX`` drones step one by one on plain floats; each row must get its own
    drone's constants (effects, airframe) and the batched arrays' doubles, bit for bit, with
    every drone different and the edges of the test above."""
    from cfrl.sim.effects import ROW_PATH_MAX

    fw, ident = load_named("nanobench-cf21-fwcal"), load_named("nanobench-cf21-id")
    effs = [fw.effects, Effects(compensation=True), Effects(battery=True, motor_trim=(1.0, 0.9, 1.05, 1.0)),
            ident.effects]
    models = [fw.model, fw.model, ident.model, ident.model]
    assert len(effs) <= ROW_PATH_MAX
    rows = Actuator(effs, 0.001, models)
    batch = Actuator(effs, 0.001, models)
    rng = np.random.default_rng(11)
    for i in range(2000):
        u = rng.uniform(-5000.0, 90000.0, (4, 4))
        u[i % 4, (i // 4) % 4] = 0.0
        if i % 89 == 0:
            u[2, 1] = np.nan
        v = rng.uniform(1.5, 4.3, 4)
        r1, s1 = rows.step(u, v)
        r2, s2 = batch._step_batch(u, v)
        assert np.array_equal(r1, r2, equal_nan=True) and np.array_equal(s1, s2, equal_nan=True), (u, v)
        assert np.array_equal(rows.v_filtered, batch.v_filtered)
