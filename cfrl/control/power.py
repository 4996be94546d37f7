"""Quadrotor power distribution (legacy and force/torque) and the PWM to rotor-speed map.

``power_distribution`` follows ``power_distribution_quadrotor.c`` for ``controlModeLegacy``
(PID, Mellinger): r = roll/2 and p = pitch/2 truncated to int16, per-motor sums truncated to
int32; :func:`power_distribution_force_torque` for ``controlModeForceTorque`` (Lee): each
motor's force from thrust (N) and torques (N·m) over the arm and ``THRUST2TORQUE``, floored at
0 and scaled by 65535 / ``THRUST_MAX``.  Then both cap alike: all four reduced by the excess
over 65535 and floored at the idle thrust (0 on a CF2.x without arming).

The firmware compensates the PWM for battery voltage between those two steps; the PWM to
RPM map below is the one fitted to compensated motors, so the simulation applies no
separate compensation (the battery's sag shows in ``pm.vbat`` only).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from cfrl.control.ops import SCALAR, ScalarOps
from cfrl.model import CF2X

PWM_MAX = 65535



INT32_MAX = 2147483647.0
INT32_MIN = -2147483648.0


_F32_PACK = struct.Struct("<f")


def _round32(x: Any) -> float:
    """``x`` rounded to the nearest float32, as a plain float; ±inf beyond float32's range
    (as the C conversion and ``np.float32`` give)."""
    try:
        return _F32_PACK.unpack(_F32_PACK.pack(x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def _f32_array(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def _out(x: Any) -> Any:
    """Back to Python float (one drone) or float64 arrays (a batch) after float32 sums."""
    return float(x) if np.ndim(x) == 0 else x.astype(np.float64)


def power_distribution(
    thrust: Any, roll: Any, pitch: Any, yaw: Any, idle: float = 0.0, ops: ScalarOps | Any = SCALAR
) -> tuple[Any, Any, Any, Any]:
    """Motor PWM commands m1..m4 (0–65535) from legacy control outputs."""
    r = ops.trunc(roll / 2.0)
    p = ops.trunc(pitch / 2.0)
    # the firmware sums in float32 (control->thrust is a float, the int16 terms convert to
    # float exactly): every partial sum rounds to float32 before the int32 truncation
    if ops is SCALAR:
        # one drone, every tick: float32 rounding on plain floats (a double holds any sum of
        # two float32 exactly enough that rounding it once gives the float32 sum)
        t, rr, pp, yy = _round32(thrust), _round32(r), _round32(p), _round32(yaw)
        s1 = _round32(_round32(_round32(t - rr) + pp) + yy)
        s2 = _round32(_round32(_round32(t - rr) - pp) - yy)
        s3 = _round32(_round32(_round32(t + rr) - pp) + yy)
        s4 = _round32(_round32(_round32(t + rr) + pp) - yy)
    else:
        # a thrust beyond float32's range becomes inf as the C's float conversion makes it
        # (the fuzz tests send such setpoints); numpy's overflow warning says nothing more
        with np.errstate(over="ignore"):
            t, rr, pp, yy = _f32_array(thrust), _f32_array(r), _f32_array(p), _f32_array(yaw)
        s1, s2 = _out(t - rr + pp + yy), _out(t - rr - pp - yy)
        s3, s4 = _out(t + rr - pp + yy), _out(t + rr + pp - yy)
    # the motors are int32 in the C: the STM32's float-to-int conversion (VCVT) saturates at
    # the int32 range, so a thrust of 1e14 is INT32_MAX and the cap below gives exactly 65535
    # (in float64 the difference of two numbers near 1e14 would round off by one)
    m1 = ops.clip(ops.trunc(s1), INT32_MIN, INT32_MAX)
    m2 = ops.clip(ops.trunc(s2), INT32_MIN, INT32_MAX)
    m3 = ops.clip(ops.trunc(s3), INT32_MIN, INT32_MAX)
    m4 = ops.clip(ops.trunc(s4), INT32_MIN, INT32_MAX)
    return _cap(m1, m2, m3, m4, idle, ops)


def _cap(m1: Any, m2: Any, m3: Any, m4: Any, idle: float,
         ops: ScalarOps | Any) -> tuple[Any, Any, Any, Any]:
    """``powerDistributionCap``: all four lowered by the highest's excess over 65535."""
    highest = ops.maximum(ops.maximum(m1, m2), ops.maximum(m3, m4))
    reduction = ops.maximum(highest - PWM_MAX, 0.0)
    return (
        ops.maximum(m1 - reduction, idle),
        ops.maximum(m2 - reduction, idle),
        ops.maximum(m3 - reduction, idle),
        ops.maximum(m4 - reduction, idle),
    )


# platform_defaults_cf2.h of a default cf2 build (CONFIG_ENABLE_THRUST_BAT_COMPENSATED with
# CONFIG_CRAZYFLIE_21_PLUS): the arm (m), the N per motor of a full command, the yaw torque per N
_F32 = np.float32
ARM_LENGTH = _F32(0.046)
THRUST_MAX = _F32(0.12)
THRUST2TORQUE = _F32(0.0069928948992470565)
_ARM = _F32(0.707106781) * ARM_LENGTH
_QUARTER = _F32(0.25)


def power_distribution_force_torque(thrust_si: float, torque_x: float, torque_y: float,
                                    torque_z: float, idle: float = 0.0) -> tuple[float, ...]:
    """Motor PWM m1..m4 from ``controlModeForceTorque`` outputs: thrust N, torques N·m (body
    x, y, z), in float32 as the C; a NaN raises ``ValueError`` at the int conversion (the
    caller's non-finite path, as for the legacy mode)."""
    with np.errstate(all="ignore"):
        roll = _QUARTER / _ARM * _F32(torque_x)
        pitch = _QUARTER / _ARM * _F32(torque_y)
        thrust = _QUARTER * _F32(thrust_si)
        yaw = _QUARTER * _F32(torque_z) / THRUST2TORQUE
        forces = (thrust - roll - pitch - yaw, thrust - roll + pitch + yaw,
                  thrust + roll + pitch - yaw, thrust + roll - pitch + yaw)
        scale = _F32(PWM_MAX)
        m = [float(math.trunc(min(float(f / THRUST_MAX * scale), INT32_MAX)))
             if not f < 0 else 0.0 for f in forces]
    return _cap(m[0], m[1], m[2], m[3], idle, SCALAR)


def pwm_to_rpm(pwm: np.ndarray, model: CF2X | Any) -> np.ndarray:
    """Rotor speed, RPM, for PWM counts (N, 4); a motor at 0 PWM is stopped.

    ``model`` is one :class:`CF2X` or per-drone constants as (N, 1) columns (a batch)."""
    pwm = np.clip(np.asarray(pwm, dtype=float), 0.0, PWM_MAX)
    return np.where(pwm > 0.0, model.pwm2rpm_scale * pwm + model.pwm2rpm_const, 0.0)


def thrust_to_pwm(thrust_n: float, model: CF2X) -> float:
    """PWM that makes one motor give ``thrust_n`` newtons (inverse of the map), counts."""
    rpm = float(np.sqrt(max(thrust_n, 0.0) / model.kf))
    return float(np.clip((rpm - model.pwm2rpm_const) / model.pwm2rpm_scale, 0.0, PWM_MAX))
