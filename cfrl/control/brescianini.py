"""A port of the Crazyflie firmware's Brescianini controller (``controller_brescianini.c``,
2026.08): Brescianini, Hehn and D'Andrea, "Nonlinear quadrocopter attitude control" (ETH
Zürich 2013), as ``stabilizer.controller`` 4 runs it.

Two rates: every tenth stabilizer tick (100 Hz) the outer loop turns the position and
velocity errors into a desired acceleration (second-order time constants ``tau_xy``/``tau_z``,
damping ``zeta_xy``/``zeta_z``, each axis within ±``coll_max``; a collective over
``coll_max`` m/s² scaled back with ``coll_fairness``), splits the attitude error into the
reduced (thrust-axis) and full (with yaw) errors mixed by ``mixing_factor``, and sets body-rate
targets (``2/tau_rp`` per unit of error quaternion, the setpoint's yaw rate added, limited to
30 / 10 rad/s with the C's reversal heuristic).  Every tick (1 kHz) the rate loop asks for the
torque ``J·(ω_target − ω)/tau`` (``tau_rp_rate`` 0.015 s, ``tau_yaw_rate`` 0.0075 s, the
C's full inertia matrix) and the thrust ``collective · CF_MASS``; z disabled → zero output.
Output: ``controlModeForceTorque`` (N, N·m).  It reads no setpoint mode but z's: position,
velocity, acceleration and ``attitude.yaw`` are taken whatever the setpoint says of them.

Its memory is the C's statics (rate targets, collective): the firmware's init does not clear
them, and neither does :meth:`BrescianiniController.init`.  Every value is float32 as in the C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from cfrl.control.f32math import (
    DEG2RAD,
    ONE,
    TWO,
    ZERO,
    F,
    Mat,
    Vec,
    mvmul,
    vcross,
    vdot,
    vnormalize,
)
from cfrl.control.lee import ForceTorqueOutput
from cfrl.control.pid_position import StabMode
from cfrl.control.setpoint import Setpoint

OUTER_EVERY = 10
"""``RATE_DO_EXECUTE(RATE_100_HZ, tick)``: the outer loop on every tenth 1 kHz tick."""
GRAVITY = F(9.81)
CF_MASS = F(0.029)
ARCMINUTE = F(F(3.14159265358979323846) / F(10800.0))
INERTIA: Mat = ((F(16.6e-6), F(0.83e-6), F(0.72e-6)),
                (F(0.83e-6), F(16.6e-6), F(1.8e-6)),
                (F(0.72e-6), F(1.8e-6), F(29.3e-6)))
"""``CRAZYFLIE_INERTIA``, kg·m²."""
# the C's file-scope constants that no parameter reaches
TAU_RP_RATE, TAU_YAW_RATE = F(0.015), F(0.0075)
COLL_MIN, COLL_MAX = F(1.0), F(18.0)
OMEGA_RP_MAX, OMEGA_YAW_MAX = F(30.0), F(10.0)
HEURISTIC_RP, HEURISTIC_YAW = F(12.0), F(5.0)

Quat = tuple[Any, Any, Any, Any]


@dataclass
class BrescianiniParams:
    """The ``ctrlAtt`` parameter group (the C's names and defaults): time constants s,
    damping ratios, the mixing factor and the thrust-reduction fairness (0–1)."""

    tau_xy: float = 0.3
    zeta_xy: float = 0.85
    tau_z: float = 0.3
    zeta_z: float = 0.85
    tau_rp: float = 0.25
    mixing_factor: float = 1.0
    coll_fairness: float = 0.25


PARAM_NAMES = tuple(f.name for f in fields(BrescianiniParams))
"""``ctrlAtt.*`` in the C's PARAM_ADD order."""
DEFAULT_PARAMS = {f"ctrlAtt.{n}": getattr(BrescianiniParams(), n) for n in PARAM_NAMES}


def _constrain(x: Any, lo: Any, hi: Any) -> Any:
    """num.c ``constrain``: ``fminf(max, fmaxf(min, x))`` (NaN gives ``min``)."""
    lo_x = lo if math.isnan(x) or lo > x else x
    return hi if hi < lo_x else lo_x


def _qqmul(q: Quat, p: Quat) -> Quat:
    qx, qy, qz, qw = q
    px, py, pz, pw = p
    return (qw * px + qz * py - qy * pz + qx * pw, -qz * px + qw * py + qx * pz + qy * pw,
            qy * px - qx * py + qw * pz + qz * pw, -qx * px - qy * py - qz * pz + qw * pw)


def _qneg(q: Quat) -> Quat:
    return (-q[0], -q[1], -q[2], -q[3])


def _qnormalize(q: Quat) -> Quat:
    s = ONE / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (s * q[0], s * q[1], s * q[2], s * q[3])


def _axis_to(a: Vec, b: Vec) -> tuple[Any, Vec]:
    """The angle between unit vectors and the rotation axis a → b ((1, 1, 0) under an
    arcminute, as the C)."""
    alpha = np.arccos(_constrain(vdot(a, b), -ONE, ONE))
    axis: Vec = vnormalize(vcross(a, b)) if abs(alpha) > ARCMINUTE else (ONE, ONE, ZERO)
    return alpha, axis


@dataclass
class BrescianiniState:
    """The C's statics: body-rate targets rad/s, collective m/s², the last torque N·m."""

    omega: Vec = (ZERO, ZERO, ZERO)
    thrust: Any = ZERO
    torque: Vec = (ZERO, ZERO, ZERO)


def outer_loop(p: BrescianiniParams, s: BrescianiniState, sp: Setpoint, pos: Any, vel: Any,
               quat: Any, omega: Vec) -> None:
    """The 100 Hz update of the rate targets and collective (``s``, in place)."""
    qx, qy, qz, qw = (F(v) for v in quat)
    r02 = TWO * qx * qz + TWO * qw * qy
    r12 = TWO * qy * qz - TWO * qw * qx
    r22 = qw * qw - qx * qx - qy * qy + qz * qz
    p_err = tuple(F(a) - F(b) for a, b in zip(sp.pos, pos, strict=True))
    v_err = tuple(F(a) - F(b) for a, b in zip(sp.vel, vel, strict=True))
    tau_xy, zeta_xy, tau_z, zeta_z = F(p.tau_xy), F(p.zeta_xy), F(p.tau_z), F(p.zeta_z)
    acc = []
    for i, (tau, zeta, base) in enumerate(((tau_xy, zeta_xy, ZERO), (tau_xy, zeta_xy, ZERO),
                                           (tau_z, zeta_z, GRAVITY))):
        a = base + ONE / tau / tau * p_err[i]
        a = a + TWO * zeta / tau * v_err[i]
        a = a + F(sp.acc[i])
        acc.append(_constrain(a, -COLL_MAX, COLL_MAX))
    if abs(acc[2] / r22) > COLL_MAX:
        x, y, z, g = acc[0], acc[1], acc[2] - GRAVITY, GRAVITY
        f = _constrain(F(p.coll_fairness), ZERO, ONE)
        a = x * x + y * y + (z * f) * (z * f)
        a = ZERO if a < 0 else a
        lin = (ONE - f) * z + g
        b = TWO * z * f * lin
        c = COLL_MAX * COLL_MAX - lin * lin
        c = ZERO if c < 0 else c
        r = ZERO
        if not abs(a) < F(1e-6):
            r = _constrain((-b + np.sqrt(b * b + F(4.0) * a * c)) / (TWO * a), ZERO, ONE)
        acc = [r * x, r * y, (r * f + (ONE - f)) * z + g]
    coll = _constrain(acc[2] / r22, COLL_MIN, COLL_MAX)
    z_des = vnormalize((acc[0], acc[1], acc[2]))
    z_cur = vnormalize((r02, r12, r22))

    alpha, axis = _axis_to(z_cur, z_des)
    sh, ch = np.sin(alpha / TWO), np.cos(alpha / TWO)
    reduced: Quat = (sh * axis[0], sh * axis[1], sh * axis[2], ch)
    if ch < 0:
        reduced = _qneg(reduced)
    reduced = _qnormalize(reduced)

    alpha, axis = _axis_to((ZERO, ZERO, ONE), z_des)
    sh, ch = np.sin(alpha / TWO), np.cos(alpha / TWO)
    pitch_roll: Quat = (sh * axis[0], sh * axis[1], sh * axis[2], ch)
    yaw_half = DEG2RAD * F(sp.yaw_deg) / TWO
    desired = _qqmul(pitch_roll, (ZERO, ZERO, np.sin(yaw_half), np.cos(yaw_half)))
    full = _qqmul((-qx, -qy, -qz, qw), desired)
    if full[3] < 0:
        full = _qneg(full)
    full = _qnormalize(full)

    mix = F(p.mixing_factor)
    if mix <= 0:
        err = reduced
    elif mix >= 1:
        err = full
    else:
        t2 = _qnormalize(_qqmul((-reduced[0], -reduced[1], -reduced[2], reduced[3]), full))
        ang = TWO * np.arccos(_constrain(t2[3], -ONE, ONE))
        sign = -ONE if t2[2] < 0 else ONE
        t1 = (ZERO, ZERO, np.sin(ang * mix / TWO) * sign, np.cos(ang * mix / TWO))
        err = _qnormalize(_qqmul(reduced, t1))

    k = TWO / F(p.tau_rp)
    target = [k * err[0], k * err[1], k * err[2] + DEG2RAD * F(sp.yaw_rate_deg)]
    for i, (heur, top) in enumerate(((HEURISTIC_RP, OMEGA_RP_MAX), (HEURISTIC_RP, OMEGA_RP_MAX),
                                     (HEURISTIC_YAW, OMEGA_YAW_MAX))):
        # a target against the current rotation, when fast: the top rate along the rotation
        if target[i] * omega[i] < 0 and abs(omega[i]) > heur:
            target[i] = top * (-ONE if omega[i] < 0 else ONE)
    scaling = ONE
    for i, top in enumerate((OMEGA_RP_MAX, OMEGA_RP_MAX, OMEGA_YAW_MAX)):
        scaling = F(max(float(scaling), float(abs(target[i]) / top)))  # fmax, in double
    s.omega = (target[0] / scaling, target[1] / scaling, target[2] / scaling)
    s.thrust = coll


class BrescianiniController:
    """``stabilizer.controller`` 4: parameters, the C's statics, the two rates."""

    def __init__(self, params: BrescianiniParams | None = None) -> None:
        self.params = params or BrescianiniParams()
        self.state = BrescianiniState()

    def init(self) -> None:
        """``controllerBrescianiniInit``: nothing is reset (the statics stay)."""

    def update(self, sp: Setpoint, pos: Any, vel: Any, quat: Any, gyro_dps: Any,
               tick: int) -> ForceTorqueOutput:
        """One 1 kHz stabilizer tick (``gyro_dps`` the filtered gyro, deg/s)."""
        with np.errstate(all="ignore"):
            omega = (DEG2RAD * F(gyro_dps[0]), DEG2RAD * F(gyro_dps[1]), DEG2RAD * F(gyro_dps[2]))
            s = self.state
            if tick % OUTER_EVERY == 0:
                outer_loop(self.params, s, sp, pos, vel, quat, omega)
            m = sp.fw_modes
            if m is None or m.z == StabMode.DISABLE:
                return ForceTorqueOutput(0.0, 0.0, 0.0, 0.0)
            err = ((s.omega[0] - omega[0]) / TAU_RP_RATE, (s.omega[1] - omega[1]) / TAU_RP_RATE,
                   (s.omega[2] - omega[2]) / TAU_YAW_RATE)
            s.torque = mvmul(INERTIA, err)
            return ForceTorqueOutput(float(s.thrust * CF_MASS), float(s.torque[0]),
                                     float(s.torque[1]), float(s.torque[2]))

    def set_param(self, short: str, value: float) -> None:
        """Write one ``ctrlAtt`` parameter (float32, as the C stores it)."""
        setattr(self.params, short, float(F(value)))

