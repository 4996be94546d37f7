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
def test_default_helix_tracked_under_3cm_every_axis(backend, helix_traces):
    m = tracking(helix_traces[backend].pos, helix_traces[backend].ref)
    assert all(v < 0.03 for v in m.rmse_m.values()), m.rmse_m


def test_backends_agree_within_5mm(helix_traces):
    d = helix_traces["numpy"].pos - helix_traces["pybullet"].pos
    assert np.sqrt(np.mean(np.sum(d**2, axis=1))) < 0.005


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
    assert np.sqrt(np.mean(np.sum((a.pos - b.pos) ** 2, axis=1))) < 0.005
    plain = fly(low, backend="numpy")
    # near the floor the ground effect pushes the drone up before the integrator adapts
    assert (a.pos[:, 2] - plain.pos[:, 2]).max() > 1e-3
