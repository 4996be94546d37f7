"""The compiled kernel (numba, :mod:`cfrl.sim.fused`) against the numpy/Python kernel it replaces.

Both run the same floating-point operations in the same order, so they are compared to
1e-12 m (positions) and exactly (PWM counts, integers either way) over flights that use every
branch the compiled code has: per-drone gains and airframes, motor lag, ground effect and
rotor drag, external forces, the floor, every setpoint mode (position, manual attitude, hold-z,
stop, yaw by rate, thrust given), per-drone setpoint arrays, 1 and 2 ms steps, and rows frozen
and restarted.  The reference flights of ``test_kernel.py`` (recorded before the kernel) are
also flown on the numpy fallback, so both paths are held to them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.model import DEFAULT_MODEL
from cfrl.sim import fused
from cfrl.sim.aero import AeroOptions
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.state import DroneState, hover_state

pytestmark = pytest.mark.skipif(not fused.AVAILABLE, reason="numba is not installed")
TOL_M = 1e-12
N = 5


def _gains():
    return [dataclasses.replace(FIRMWARE_DEFAULTS, kp_xy=0.4 * (1 + 0.2 * i), kR_xy=70000 * (1 - 0.1 * i),
                                kd_omega_rp=200.0 * i) for i in range(N)]


def _models():
    return [DEFAULT_MODEL.replace(mass=0.027 + 0.001 * i, motor_tau=0.01 * (i % 3),
                                  pwm2rpm_scale=DEFAULT_MODEL.pwm2rpm_scale * (1 - 0.05 * i),
                                  name=f"m{i}") for i in range(N)]


def _start() -> DroneState:
    s = hover_state(np.array([0.0, 0.0, 1.0]), n=N)
    s.pos[0, 2] = DEFAULT_MODEL.collision_half_height  # one on the floor
    s.rpm[0] = 0.0
    s.omega[2] = (0.3, -0.2, 0.5)  # one spinning
    return s


def _setpoint(k: int) -> Setpoint:
    """A schedule through every branch of the compiled Mellinger."""
    ramp = np.linspace(0.0, 0.3, N)
    if k < 60:
        return Setpoint(pos=(0.2, -0.1, 1.1), vel=(0.1, 0.0, 0.0), acc=(0.0, 0.2, 0.0), yaw_deg=20.0)
    if k < 90:  # per-drone arrays, yaw by rate
        return Setpoint(pos=np.column_stack([ramp, -ramp, 1.0 + ramp]), yaw_rate_deg=np.full(N, 30.0),
                        yaw_rate_mode=True)
    if k < 120:  # attitude and thrust given
        return Setpoint(mode=Mode.MANUAL, roll_deg=5.0, pitch_deg=-3.0, yaw_deg=10.0,
                        roll_rate_deg=2.0, pitch_rate_deg=-1.0, thrust=38000.0 + 1000.0 * ramp)
    if k < 150:  # hold z, level out
        return Setpoint(mode=Mode.HOLD_Z, pos=(0.0, 0.0, 0.9))
    if k < 160:  # z disabled: the setpoint's thrust in the position branch
        return Setpoint(pos=(0.0, 0.0, 1.0), thrust=36000.0, thrust_given=True)
    if k < 175:
        return Setpoint(mode=Mode.STOP)
    return Setpoint(pos=(0.0, 0.0, 1.0))


def _fly(fused_on: bool, ticks: int, aero: AeroOptions, steps: int = 200):
    loop = ClosedLoop(N, "mellinger", _gains(), _models(), aero, ticks, fused=fused_on)
    assert loop.fused is fused_on
    loop.set_state(_start())
    rng = np.random.default_rng(3)
    forces = rng.normal(0.0, 0.02, (steps, N, 3))
    pos, pwm = [], []
    snap = None
    for k in range(steps):
        pwm.append(loop.step(_setpoint(k), forces[k]))
        pos.append(loop.state().pos.copy())
        if k == 40:
            snap = loop.snapshot()
        if k == 70:  # freeze one row, restart another
            loop.restore(snap, np.array([False, True, False, False, False]))
            loop.reset(np.array([False, False, False, True, False]),
                       hover_state(np.array([0.0, 0.0, 0.5]), n=N))
    return np.array(pos), np.array(pwm), loop


@pytest.mark.parametrize("ticks", [1, 2])
@pytest.mark.parametrize("aero", [AeroOptions(), AeroOptions(ground_effect=True, drag=True)])
def test_compiled_kernel_flies_as_the_numpy_kernel(ticks: int, aero: AeroOptions) -> None:
    p_fast, u_fast, fast = _fly(True, ticks, aero)
    p_np, u_np, slow = _fly(False, ticks, aero)
    np.testing.assert_allclose(p_fast, p_np, rtol=0.0, atol=TOL_M)
    np.testing.assert_array_equal(u_fast, u_np)
    s_fast, s_np = fast.state(), slow.state()
    for f in ("vel", "quat", "omega", "rpm"):
        np.testing.assert_allclose(getattr(s_fast, f), getattr(s_np, f), rtol=1e-12, atol=1e-12, err_msg=f)
    # the controller memory too (what a snapshot carries)
    for a, b in zip(fast.snapshot().memory, slow.snapshot().memory, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    # and the flight did what the schedule asks: it moved, it stopped on the floor at the end
    assert np.ptp(p_np[:, :, 0]) > 1e-3
    assert np.all(u_np[165] == 0.0)


def test_one_drone_compiled_as_on_floats() -> None:
    """N = 1: the compiled batch of one against the scalar (Python float) controller."""
    out = []
    for on in (True, False):
        loop = ClosedLoop(1, "mellinger", FIRMWARE_DEFAULTS, fused=on)
        assert loop.scalar is (not on)
        loop.set_state(hover_state(np.array([0.0, 0.0, 1.0])))
        out.append(loop.run(300, lambda k: Setpoint(pos=(0.3, 0.1, 1.2), yaw_deg=30.0)))
    np.testing.assert_allclose(out[0].pos, out[1].pos, rtol=0.0, atol=TOL_M)
    np.testing.assert_array_equal(out[0].pwm, out[1].pwm)


def test_reference_flights_on_the_numpy_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without numba the kernel is the numpy code, held to the same pre-kernel recordings."""
    import test_kernel as ref  # tests/sim is on the path (pytest rootdir-relative imports)

    monkeypatch.setattr(fused, "AVAILABLE", False)
    assert not ClosedLoop(2).fused and not ClosedLoop(2).physics.fused
    ref.test_fly_equals_the_loop_before_the_kernel()
    ref.test_fly_batch_and_tuning_flights_equal_the_loops_before()
    ref.test_hover_batch_equals_the_loop_before("closed-loop")
    ref.test_replay_at_2ms_equals_the_fast_path_before()
    ref.test_frozen_rows_stay_and_reset_rows_start_over()


def _pid_setpoint(k: int) -> Setpoint:
    """A schedule through the PID's setpoint modes (each change re-initialises its PIDs)."""
    ramp = np.linspace(0.0, 0.3, N)
    if k < 80:
        return Setpoint(pos=(0.2, -0.1, 1.1), yaw_deg=170.0)
    if k < 120:  # per-drone positions, yaw by rate across ±180°
        return Setpoint(pos=np.column_stack([ramp, -ramp, 1.0 + ramp]), yaw_rate_deg=400.0,
                        yaw_rate_mode=True)
    if k < 150:  # velocities, in the world frame then the body frame
        return Setpoint(vel=(0.3, -0.2, 0.1), xy_velocity_mode=True, z_velocity_mode=True)
    if k < 170:
        return Setpoint(vel=(0.1, 0.2, 0.0), pos=(0.0, 0.0, 1.0), xy_velocity_mode=True,
                        velocity_body=True)
    if k < 200:  # attitude and thrust given, then rates
        return Setpoint(mode=Mode.MANUAL, roll_deg=4.0, pitch_deg=-3.0, yaw_deg=10.0,
                        thrust=38000.0 + 1000.0 * ramp)
    if k < 220:
        return Setpoint(mode=Mode.MANUAL, roll_rate_deg=20.0, pitch_rate_deg=-10.0, rp_rate_mode=True,
                        thrust=37000.0)
    if k < 240:
        return Setpoint(mode=Mode.HOLD_Z, pos=(0.0, 0.0, 0.9), roll_deg=2.0)
    if k < 255:
        return Setpoint(mode=Mode.STOP)
    return Setpoint(pos=(0.0, 0.0, 1.0))


@pytest.mark.parametrize("ticks", [1, 2])
def test_compiled_pid_flies_as_one_scalar_pid_per_drone(ticks: int) -> None:
    out = []
    for on in (True, False):
        loop = ClosedLoop(N, "pid", model=_models(), ticks_per_step=ticks, fused=on)
        assert loop._pid_fused is on
        loop.set_state(_start())
        forces = np.random.default_rng(4).normal(0.0, 0.02, (300, N, 3))
        pos, pwm = [], []
        for k in range(300):
            pwm.append(loop.step(_pid_setpoint(k), forces[k]))
            pos.append(loop.state().pos.copy())
            if k == 60:
                snap = loop.snapshot()
            if k == 95:  # one row frozen back, one started over (its tick count runs on)
                loop.restore(snap, np.array([False, True, False, False, False]))
                loop.reset(np.array([False, False, False, True, False]),
                           hover_state(np.array([0.0, 0.0, 0.5]), n=N))
        out.append((np.array(pos), np.array(pwm), loop.state()))
    (p1, u1, s1), (p2, u2, s2) = out
    np.testing.assert_allclose(p1, p2, rtol=0.0, atol=TOL_M)
    np.testing.assert_array_equal(u1, u2)
    np.testing.assert_allclose(s1.quat, s2.quat, rtol=0.0, atol=1e-12)
    # the schedule flew: the drones moved, the stop stopped the motors
    assert np.ptp(p2[:, :, 0]) > 1e-3
    assert np.all(u2[250] == 0.0)
