"""The Mellinger port against the firmware's conventions, number by number."""

import math

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS as G
from cfrl.control.mellinger import MellingerState, mellinger_step
from cfrl.control.ops import BATCH, SCALAR
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.model import GRAVITY

LEVEL = (0.0, 0.0, 0.0, 1.0)
ZERO = (0.0, 0.0, 0.0)


def _step(sp, pos=ZERO, vel=ZERO, quat=LEVEL, gyro=ZERO, state=None):
    return mellinger_step(G, state or MellingerState(), sp, pos, vel, quat, gyro, SCALAR)


def test_hover_thrust_is_mass_thrust_times_weight():
    out = _step(Setpoint(pos=(0.0, 0.0, 1.0)), pos=(0.0, 0.0, 1.0))
    assert out.thrust == pytest.approx(132000 * 0.029 * GRAVITY, rel=1e-12)  # ≈ 37553
    assert (out.roll, out.pitch, out.yaw) == (0.0, 0.0, 0.0)


def test_pure_roll_error_is_two_sin_theta_without_half():
    th = 0.01
    q = (math.sin(th / 2), 0.0, 0.0, math.cos(th / 2))
    out = _step(Setpoint(), quat=q)
    # M.x = -kR_xy · 2 sin θ, truncated toward zero as a C int16 conversion
    assert out.roll == math.trunc(-70000 * 2 * math.sin(th))
    assert out.pitch == 0.0


def test_first_call_uses_previous_rate_zero():
    w = 10.0  # deg/s about body x
    out = _step(Setpoint(), gyro=(w, 0.0, 0.0))
    rate = math.radians(w)
    expected = 20000 * (0.0 - rate) + 200 * ((0.0 - 0.0) - (rate - 0.0)) / 0.002
    assert out.roll == math.trunc(expected)


def test_legacy_pitch_sign_and_yaw_is_minus_mz():
    # a pitch-rate about body +y reads as negative legacy pitch rate
    out = _step(Setpoint(), gyro=(0.0, 1.0, 0.0))
    rate_pitch = -math.radians(1.0)
    expected = 20000 * (0.0 - rate_pitch) + 200 * (-(rate_pitch - 0.0)) / 0.002
    assert out.pitch == math.trunc(expected) and out.pitch > 0
    out = _step(Setpoint(), gyro=(0.0, 0.0, 2.0))
    mz = 12000 * (0.0 - math.radians(2.0))
    assert out.yaw == math.trunc(-mz) and out.yaw > 0


def test_torques_clamp_to_int16_range():
    th = 0.5
    out = _step(Setpoint(), quat=(math.sin(th / 2), 0.0, 0.0, math.cos(th / 2)))
    assert out.roll == -32000.0


def test_integrators_update_before_use_and_clamp():
    s = MellingerState()
    _step(Setpoint(pos=(0.0, 0.0, 1.0)), state=s)
    assert s.i_error_z == pytest.approx(1.0 * 0.002)
    for _ in range(1000):
        _step(Setpoint(pos=(10.0, 0.0, 1.0)), pos=(0.0, 0.0, 1.0), state=s)
    assert s.i_error_x == G.i_range_xy


def test_non_positive_thrust_resets_integrators_and_zeroes_torques():
    s = MellingerState(i_error_x=0.3, i_error_m_z=5.0)
    sp = Setpoint(acc=(0.0, 0.0, -2 * GRAVITY))  # asks for downward force: thrust < 0
    out = _step(sp, gyro=(50.0, 0.0, 0.0), state=s)
    assert out.thrust < 0
    assert (out.roll, out.pitch, out.yaw) == (0.0, 0.0, 0.0)
    assert s.i_error_x == 0.0 and s.i_error_m_z == 0.0


def test_manual_mode_passes_thrust_through():
    out = _step(Setpoint(mode=Mode.MANUAL, thrust=30000.0, roll_deg=0.0, pitch_deg=0.0))
    assert out.thrust == 30000.0


def test_scalar_and_batch_paths_agree():
    rng = np.random.default_rng(0)
    n = 16
    pos = rng.normal(0, 0.3, (n, 3))
    vel = rng.normal(0, 0.2, (n, 3))
    q = rng.normal(0, 1, (n, 4)) * np.array([0.05, 0.05, 0.3, 1.0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    gyro = rng.normal(0, 20, (n, 3))
    sp = Setpoint(pos=(0.1, -0.2, 1.0), vel=(0.1, 0.0, 0.05), acc=(0.0, 0.2, 0.0), yaw_deg=10.0)
    from cfrl.control.batch_gains import BatchGains

    sb = MellingerState()
    batch = mellinger_step(BatchGains(G, n), sb, sp, pos, vel, q, gyro, BATCH)
    for i in range(n):
        one = mellinger_step(G, MellingerState(), sp, pos[i].tolist(), vel[i].tolist(),
                             q[i].tolist(), gyro[i].tolist(), SCALAR)
        assert batch.thrust[i] == pytest.approx(one.thrust, rel=1e-12)
        assert (batch.roll[i], batch.pitch[i], batch.yaw[i]) == (one.roll, one.pitch, one.yaw)


def test_position_loop_axes_are_the_gains_the_position_loop_applies():
    # Level drone, one step from a state whose z integrator sits just under its clamp: the
    # desired force vector (thrust / massThrust along z_B, z_B_des its direction) must be
    # m·(a + g·e_z) + kp·e + kd·ė + ki·clip(I + e·dt, ±i_range) with the helper's gains.
    from cfrl.control.gains import MellingerGains
    from cfrl.control.mellinger import DT, position_loop_axes

    g = MellingerGains(kp_xy=0.5, kd_xy=0.3, ki_xy=0.07, kp_z=1.1, kd_z=0.45, ki_z=0.09,
                       i_range_xy=1.5, i_range_z=0.3)
    kp, kd, ki, i_range = (np.array(a) for a in position_loop_axes(g))
    e, ev, acc = np.array([0.2, -0.1, 0.3]), np.array([0.05, 0.1, -0.2]), np.array([0.4, -0.3, 0.1])
    i0 = np.array([0.01, -0.02, 0.2995])
    s = MellingerState(i_error_x=i0[0], i_error_y=i0[1], i_error_z=i0[2])
    out = mellinger_step(g, s, Setpoint(pos=tuple(e), vel=tuple(ev), acc=tuple(acc)), ZERO, ZERO,
                         LEVEL, ZERO, SCALAR)
    integral = np.clip(i0 + e * DT, -i_range, i_range)
    assert integral[2] == 0.3  # the clamp binds on z
    want = g.mass * (acc + [0.0, 0.0, GRAVITY]) + kp * e + kd * ev + ki * integral
    tz = out.thrust / g.massThrust
    zd = np.array(s.z_axis_desired)
    np.testing.assert_allclose(zd * tz / zd[2], want, rtol=1e-12)
    np.testing.assert_allclose([s.i_error_x, s.i_error_y, s.i_error_z], integral, rtol=1e-12)
