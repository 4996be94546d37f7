"""Both physics backends fly the firmware Mellinger as issue 2 demands, and agree."""

import numpy as np
import pytest

from cfrl.analysis.metrics import tracking
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.trajectories import Helix, Hover
from cfrl.model import DEFAULT_MODEL, GRAVITY
from cfrl.sim.backend import make_physics
from cfrl.sim.closed_loop import fly, fly_batch
from cfrl.sim.state import DroneState

BACKENDS = ["numpy", "pybullet"]


@pytest.fixture(scope="module")
def helix_traces():
    return {b: fly(Helix(), gains=FIRMWARE_DEFAULTS, backend=b) for b in BACKENDS}


@pytest.mark.parametrize("backend", BACKENDS)
def test_hover_10s_within_1cm(backend):
    tr = fly(Hover((0.0, 0.0, 1.0), duration=10.0), backend=backend)
    err = np.linalg.norm(tr.pos - tr.ref, axis=1)
    assert err.max() < 0.01


@pytest.mark.parametrize("backend", BACKENDS)
def test_hover_altitude_offset_is_the_thrust_map_worked_by_hand(backend):
    g, m = FIRMWARE_DEFAULTS, DEFAULT_MODEL
    tr = fly(Hover((0.0, 0.0, 1.0), duration=10.0), gains=g, backend=backend)
    e = tr.pos[:, 2] - tr.ref[:, 2]
    # By hand: to hover, each motor needs rpm = √(m·g / 4kf) = 14 476 and so a PWM of
    # (rpm − 4070.3)/0.2685 = 38 755; the Mellinger sends massThrust·F with
    # F = m_fw·g + kp_z·(z_ref − z) (+ the integrator), so the drone hangs where
    # kp_z·(z_ref − z) = PWM/massThrust − m_fw·g: 7.3 mm low.  The z integrator then
    # removes it with τ = kp_z/ki_z = 25 s.  The transient (ω = √(kp/m) = 6.8 rad/s, ζ ≈ 1.1)
    # is gone after 1 s; the linearised thrust map and the integrator's own start leave 5 %.
    rpm = np.sqrt(m.mass * GRAVITY / (4.0 * m.kf))
    pwm = (rpm - m.pwm2rpm_const) / m.pwm2rpm_scale
    e0 = -(pwm / g.massThrust - g.mass * GRAVITY) / g.kp_z
    tau = g.kp_z / g.ki_z
    for t in (1.0, 5.0, 9.9):
        k = int(round(t / 0.002))
        assert e[k] == pytest.approx(e0 * np.exp(-t / tau), rel=0.05), (t, e[k], e0)
    assert tr.pwm[-1] == pytest.approx([pwm] * 4, abs=60)  # the integrator's share, < 0.2 %


def test_helix_rmse_is_the_figure_in_bench_results(helix_traces):
    import json
    from pathlib import Path

    rec = json.loads((Path(__file__).resolve().parents[2] / "bench" / "results" / "sim_quality.json")
                     .read_text())["mellinger_firmware"]
    for b in BACKENDS:
        m = tracking(helix_traces[b].pos, helix_traces[b].ref)
        # the same deterministic flight; docs/benchmarks.md shows these to 0.1 mm, so a change of
        # 0.05 mm would make its figure wrong: rerun bench/sim_quality.py when the physics or
        # the controller changes on purpose
        assert m.rmse_m == pytest.approx(rec[b]["rmse_m"], abs=5e-5), b


def test_backends_agree_to_float_rounding(helix_traces):
    d = helix_traces["numpy"].pos - helix_traces["pybullet"].pos
    # the two backends integrate the same equations in float64: over 5000 steps their paths
    # differ by rounding only (measured 1e-12 m RMS); 1e-9 m leaves a 1000× margin and still
    # fails on any modelling difference (a 1 µm one)
    assert np.sqrt(np.mean(np.sum(d**2, axis=1))) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_wind_force_moves_a_free_drone_as_f_equals_ma(backend):
    phys = make_physics(backend, dt=0.002)
    s = DroneState.at_rest(1, np.array([0.0, 0.0, 5.0]))
    phys.reset(s)
    force = np.array([[0.01, -0.02, 0.0]])
    phys.external_force = force
    steps = 250  # 0.5 s, motors off: free fall plus the push
    for _ in range(steps):
        phys.step(np.zeros((1, 4)))
    t = steps * phys.dt
    st = phys.state()
    a = force[0] / DEFAULT_MODEL.mass
    # semi-implicit Euler: x = a dt² k(k+1)/2
    k = steps
    expected_xy = a[:2] * phys.dt**2 * k * (k + 1) / 2
    assert st.pos[0, :2] == pytest.approx(expected_xy, rel=1e-6)
    assert st.vel[0, :2] == pytest.approx(a[:2] * t, rel=1e-6)
    assert st.vel[0, 2] == pytest.approx(-GRAVITY * t, rel=1e-6)
    phys.close()


def test_batch_matches_single_drone():
    single = fly(Helix(duration=2.0), backend="numpy")
    batch = fly_batch(Helix(duration=2.0), FIRMWARE_DEFAULTS, n=3)
    for i in range(3):
        assert np.allclose(batch.pos[:, i], single.pos, atol=1e-9)


def test_drone_rests_on_the_floor_with_motors_off():
    for backend in BACKENDS:
        phys = make_physics(backend)
        phys.reset(DroneState.at_rest(1, np.array([0.0, 0.0, 0.2])))
        for _ in range(500):
            phys.step(np.zeros((1, 4)))
        z = phys.state().pos[0, 2]
        assert z == pytest.approx(DEFAULT_MODEL.collision_half_height, abs=2e-3), backend
        phys.close()


def test_backends_agree_with_ground_effect_and_drag_near_the_floor():
    from cfrl.sim.aero import AeroOptions

    aero = AeroOptions(ground_effect=True, drag=True)
    low = Helix(z0=0.1, duration=4.0)
    a = fly(low, backend="numpy", aero=aero)
    b = fly(low, backend="pybullet", aero=aero)
    # float rounding only, as on the plain helix (measured 3e-14 m RMS)
    assert np.sqrt(np.mean(np.sum((a.pos - b.pos) ** 2, axis=1))) < 1e-9
    plain = fly(low, backend="numpy")
    # near the floor the ground effect pushes the drone up before the integrator adapts
    assert (a.pos[:, 2] - plain.pos[:, 2]).max() > 1e-3


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_pybullet_single_drone_rotor_speeds_are_the_batched_functions_doubles(tau):
    """The pybullet backend computes one drone's rotor speeds on plain floats; they must be
    ``motor_step(pwm_to_rpm(...))`` exactly (the numpy backend's path), NaN and the cap included."""
    import dataclasses

    from cfrl.control.power import pwm_to_rpm
    from cfrl.sim.aero import motor_step

    model = dataclasses.replace(DEFAULT_MODEL, motor_tau=tau)
    phys = make_physics("pybullet", n=1, dt=0.001, model=model)
    rng = np.random.default_rng(3)
    try:
        for i in range(500):
            pwm = rng.uniform(-1000.0, 80000.0, (1, 4))
            if i % 50 == 0:
                pwm[0, 2] = np.nan
            before = phys.state().rpm.copy()
            want = motor_step(before, pwm_to_rpm(pwm, model), model, 0.001)
            phys.step(pwm)
            assert np.array_equal(phys.state().rpm, want, equal_nan=True)
    finally:
        phys.close()
