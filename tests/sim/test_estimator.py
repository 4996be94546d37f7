"""The state estimate's error: a Gauss–Markov wander the controller holds on the setpoint."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.setpoint import Setpoint
from cfrl.errors import ConfigError
from cfrl.sim.estimator import EstimatorError, wander
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.state import hover_state


def test_the_wander_has_the_asked_spread_and_correlation():
    # a first-order Gauss-Markov process: stationary sd as asked, lag-one correlation exp(-dt/tau);
    # 400 000 steps of a 10 ms process give ~20 000 independent samples: the sd within 3 %
    dt, tau = 1e-3, 0.01
    x = wander([EstimatorError(0.02, 0.005, tau)], [0], seed=3, steps=400_000, dt=dt)[:, 0]
    assert np.std(x[:, 0]) == pytest.approx(0.02, rel=0.03)
    assert np.std(x[:, 2]) == pytest.approx(0.005, rel=0.03)
    rho = np.corrcoef(x[:-1, 1], x[1:, 1])[0, 1]
    assert rho == pytest.approx(np.exp(-dt / tau), abs=0.005)
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.05  # the axes wander independently


def test_a_drone_keeps_its_sequence_whoever_flies_beside_it():
    e = EstimatorError(0.01, 0.0, 0.5)
    both = wander([e, EstimatorError(), e, e], [7, 1, 7, 8], seed=0, steps=500, dt=1e-3)
    alone = wander([e], [7], seed=0, steps=500, dt=1e-3)
    assert np.array_equal(both[:, 0], alone[:, 0]) and np.array_equal(both[:, 2], alone[:, 0])
    assert not both[:, 1].any() and not np.allclose(both[:, 3], both[:, 0])
    with pytest.raises(ConfigError):
        EstimatorError(-0.01)
    with pytest.raises(ConfigError):
        EstimatorError(0.01, 0.0, 0.0)


def test_the_controller_holds_the_estimate_not_the_drone_on_the_setpoint():
    # an estimate 2 cm off along x and 1 cm along z: the position loop (with its integrators)
    # brings the estimate to the setpoint, so the true drone settles that far the other way
    loop = ClosedLoop(1, "mellinger", FIRMWARE_DEFAULTS, ticks_per_step=1)
    loop.set_state(hover_state(np.array([0.0, 0.0, 0.5]), n=1))
    off = np.array([[0.02, 0.0, 0.01]])
    sp = Setpoint(pos=np.array([0.0, 0.0, 0.5]))
    for _ in range(8000):
        loop.step(None, pwm=loop.command(sp, off))
    p = loop.state().pos[0]
    assert p[0] == pytest.approx(-0.02, abs=0.003) and p[1] == pytest.approx(0.0, abs=0.003)
    assert p[2] == pytest.approx(0.49, abs=0.005)
    loop.close()


def test_a_velocity_estimate_error_is_balanced_by_a_position_offset():
    # the Mellinger's x force kp·(sp − x) + kd·(0 − v_seen) (no integrator here): hovering with
    # a velocity estimate 4 cm/s too high along x, it settles where kp·x = −kd·e, x = −(kd/kp)·e
    g = FIRMWARE_DEFAULTS.replace(ki_xy=0.0)
    loop = ClosedLoop(1, "mellinger", g, ticks_per_step=1)
    loop.set_state(hover_state(np.array([0.0, 0.0, 0.5]), n=1))
    e = np.array([[0.04, 0.0, 0.0]])
    sp = Setpoint(pos=np.array([0.0, 0.0, 0.5]))
    for _ in range(8000):
        loop.step(None, pwm=loop.command(sp, None, e))
    want = -(g.kd_xy / g.kp_xy) * 0.04
    assert loop.state().pos[0, 0] == pytest.approx(want, abs=1e-3)
    assert abs(loop.state().vel[0, 0]) < 1e-3  # truly at rest, though it "sees" 4 cm/s
    loop.close()


def test_an_attitude_estimate_error_is_held_level_by_a_position_offset():
    # the estimate rolled by δ (q_seen = R_x(δ) ⊗ q): at rest the true drone is level, so the
    # seen body z is R_x(δ)·ẑ = (0, −sin δ, cos δ) and the Mellinger's force vector must point
    # there: F_y / F_z = −tan δ.  Without integrators F_y = kp_xy·(0 − y) and
    # F_z = mass·g + kp_z·(z_sp − z) (firmware units, whatever the airframe needs to hover),
    # so y = F_z·tan δ / kp_xy, F_z from the altitude the drone settles at
    g = FIRMWARE_DEFAULTS.replace(ki_xy=0.0, ki_z=0.0)
    loop = ClosedLoop(1, "mellinger", g, ticks_per_step=1)
    loop.set_state(hover_state(np.array([0.0, 0.0, 0.5]), n=1))
    delta = np.radians(3.0)
    att = np.array([[np.sin(delta / 2), 0.0, 0.0, np.cos(delta / 2)]])
    sp = Setpoint(pos=np.array([0.0, 0.0, 0.5]))
    # it settles into a limit cycle of ±0.08° and ±0.6 mm/s (the PWM's steps): judge the
    # last 2 s on average
    y, z, roll = [], [], []
    for k in range(10000):
        loop.step(None, pwm=loop.command(sp, None, None, att))
        if k >= 8000:
            s = loop.state()
            y.append(s.pos[0, 1])
            z.append(s.pos[0, 2])
            roll.append(2.0 * np.arcsin(s.quat[0, 0]))
    f_z = g.mass * 9.81 + g.kp_z * (0.5 - np.mean(z))
    assert np.mean(y) == pytest.approx(f_z * np.tan(delta) / g.kp_xy, rel=0.01)
    assert abs(loop.state().pos[0, 0]) < 1e-3
    assert abs(np.degrees(np.mean(roll))) < 0.02  # the true drone is level: 3° seen, none flown
    loop.close()
