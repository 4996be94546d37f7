"""The compiled batch PID (:mod:`cfrl.control.pid_fused`) tick for tick against the scalar port.

The kernel flies it with the firmware's default parameters (``tests/sim/test_fused.py``); here
parameters the kernel does not change are set too (``yawMaxDelta``, limits, gains), on states
drawn at random, so that every branch of the update is compared.  Both compute the same
double-precision operations: the PWM must be equal, count for count.
"""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.control import jit, pid_fused
from cfrl.control.pid import setpoint_modes
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.control.stabilizer import Stabilizer

pytestmark = pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed")


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    yaw, pitch, roll = rng.uniform(-np.pi, np.pi), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4)
    cy, sy, cp, sp, cr, sr = (np.cos(yaw / 2), np.sin(yaw / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(roll / 2), np.sin(roll / 2))
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


@pytest.mark.parametrize("setpoint", [
    Setpoint(pos=(0.5, -0.3, 1.2), yaw_deg=175.0),
    Setpoint(pos=(0.5, -0.3, 1.2), yaw_rate_deg=900.0, yaw_rate_mode=True),
    Setpoint(vel=(0.4, -0.2, 0.3), xy_velocity_mode=True, z_velocity_mode=True, velocity_body=True),
    Setpoint(mode=Mode.MANUAL, roll_rate_deg=30.0, pitch_rate_deg=-20.0, rp_rate_mode=True,
             yaw_rate_deg=-50.0, yaw_rate_mode=True, thrust=30000.0),
    Setpoint(mode=Mode.HOLD_Z, pos=(0.0, 0.0, 0.8), roll_deg=3.0, pitch_deg=-2.0),
])
def test_compiled_pid_ticks_as_the_scalar_controller(setpoint: Setpoint) -> None:
    stab = Stabilizer("pid")
    for name, value in (("pid_attitude.yawMaxDelta", 15.0), ("posCtlPid.xVelMax", 0.4),
                        ("posCtlPid.rLimit", 8.0), ("velCtlPid.vzKi", 25.0),
                        ("pid_rate.roll_kff", 1.5), ("pid_attitude.yaw_kd", 0.5)):
        stab.pid.set_param(name, value)
    prm = pid_fused.param_array(stab.pid.config)
    mem = np.zeros((1, pid_fused.MEMORY_COLUMNS))
    tick = np.zeros(1, dtype=np.int64)
    pwm = np.zeros((1, 4))
    modes = setpoint_modes(setpoint)
    m = np.array([modes.x, modes.y, modes.z, modes.roll, modes.pitch, modes.yaw, modes.quat], dtype=np.int64)
    spp = np.array([setpoint.pos], dtype=float)
    spv = np.array([setpoint.vel], dtype=float)
    sps = np.array([[float(getattr(setpoint, k)) for k in pid_fused.SP_SCALARS]])
    rows = np.zeros(3, dtype=np.int64)
    rng = np.random.default_rng(11)
    for k in range(400):
        if k % 50 == 0:  # a stop now and then: the zero-thrust re-initialisation
            sp, stop = Setpoint(mode=Mode.STOP), True
        else:
            sp, stop = setpoint, False
        p = rng.normal(0.0, 0.5, 3) + (0.0, 0.0, 1.0)
        v = rng.normal(0.0, 0.5, 3)
        q = _random_quat(rng)
        g = rng.normal(0.0, 60.0, 3)
        want = stab.tick(sp, p.tolist(), v.tolist(), q.tolist(), g.tolist())
        if stop:
            z = np.zeros((1, 3))
            args = (z, z, np.zeros((1, 7)), rows, np.zeros(7, dtype=np.int64), 0, False)
        else:
            args = (spp, spv, sps, rows, m, pid_fused.modes_code(modes), bool(setpoint.velocity_body))
        pid_fused.pid_ticks(1, tick, *args, prm, pid_fused.FILTERS, pid_fused.D_FILTER_ON,
                            pid_fused.I_LIMITS, p[None], v[None], q[None], g[None], mem, pwm)
        assert pwm[0].tolist() == list(want), k
    assert tick[0] == 400


def test_filters_on_stay_on_the_python_path() -> None:
    from cfrl.control.pid_params import PidParams

    assert pid_fused.supported(PidParams())
    assert not pid_fused.supported(PidParams(rate_filt_enable=1))
