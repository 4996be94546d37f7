"""A port of the Crazyflie firmware's Lee geometric controller (``controller_lee.c``, 2026.08).

Lee, Leok and McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)" (CDC
2010), as the firmware has it: 500 Hz (every even stabilizer tick), a position loop whose
desired force is ``acc_d + g·ẑ + Kd·ė + Kp·e + Ki·∫e`` (errors clamped to ±``Kpos_P_limit``
m and ±``Kpos_D_limit`` m/s; the integral is *not* limited: ``Kpos_I_limit`` is a parameter
the C never reads), the attitude error ``eR = ½ vee(R_desᵀR − RᵀR_des)``, the rate error
against ``ω_r = RᵀR_des·ω_des`` (``ω_des`` from the setpoint's jerk and yaw rate), an
integral on ``eR``, and the moment ``−KR·eR − Kω·eω − KI·∫eR + ω × Jω``.

Its output is ``control_t`` in ``controlModeForceTorque``: thrust in newtons, torques in N·m,
which :func:`cfrl.control.power.power_distribution_force_torque` turns into motor commands as
``power_distribution_quadrotor.c`` does.  Every value is float32 where the C is float: each
operation rounds as the STM32's FPU does, in the C's order of evaluation.

Setpoints (read off the C): any of x, y, z absolute → the position loop (yaw absolute, by
rate, from the setpoint quaternion, or 0); otherwise the attitude branch: roll and pitch
absolute with the setpoint's thrust (PWM counts read as a fraction of 4·``THRUST_MAX``), but
with z disabled and thrust below 1000 the output is zero and the integrators reset.  A
velocity setpoint (z by velocity) takes the attitude branch with its thrust, 0: the C flies
no velocity mode.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from cfrl.control.f32math import (
    DEG2RAD,
    HALF,
    ONE,
    ZERO,
    F,
    Mat,
    Vec,
    clamp,
    mat2quat,
    mcolumn,
    mcolumns,
    mmul,
    mtranspose,
    mvmul,
    quat2rotmat,
    quat2rpy,
    rpy2quat,
    state_yaw_deg,
    vadd,
    vcross,
    vdot,
    vmul,
    vneg,
    vnormalize,
    vscl,
    vsub,
    yaw_quat,
    zv,
)
from cfrl.control.pid_position import StabMode
from cfrl.control.setpoint import Setpoint

ATTITUDE_RATE_HZ = 500
DT = F(1.0) / F(ATTITUDE_RATE_HZ)
"""``(float)(1.0f/ATTITUDE_RATE)``, s."""
GRAVITY = F(9.81)
"""``GRAVITY_MAGNITUDE`` (physicalConstants.h), m/s²."""
THRUST_MAX = F(0.12)
"""N per motor a command of 65535 stands for (platform_defaults_cf2.h, the default
``CONFIG_ENABLE_THRUST_BAT_COMPENSATED`` with ``CONFIG_CRAZYFLIE_21_PLUS``)."""
MAX_THRUST = F(4) * THRUST_MAX
"""``powerDistributionGetMaxThrust()``: four motors, N."""



@dataclass
class LeeParams:
    """The ``ctrlLee`` parameter group, with the C's defaults (``g_self``): gains per axis,
    position gains in (m/s²)/m and (m/s²)/(m/s), attitude gains in N·m/rad and N·m/(rad/s),
    ``J`` the diagonal inertia kg·m², ``mass`` kg (``CF_MASS``), limits m and m/s."""

    KR_x: float = 0.007
    KR_y: float = 0.007
    KR_z: float = 0.008
    KI_x: float = 0.03
    KI_y: float = 0.03
    KI_z: float = 0.03
    Kw_x: float = 0.00115
    Kw_y: float = 0.00115
    Kw_z: float = 0.002
    J_x: float = 16.571710e-6
    J_y: float = 16.655602e-6
    J_z: float = 29.261652e-6
    Kpos_Px: float = 7.0
    Kpos_Py: float = 7.0
    Kpos_Pz: float = 7.0
    Kpos_P_limit: float = 100.0
    Kpos_Dx: float = 4.0
    Kpos_Dy: float = 4.0
    Kpos_Dz: float = 4.0
    Kpos_D_limit: float = 100.0
    Kpos_Ix: float = 0.0
    Kpos_Iy: float = 0.0
    Kpos_Iz: float = 0.0
    Kpos_I_limit: float = 2.0
    mass: float = 0.029


PARAM_NAMES = tuple(f.name for f in fields(LeeParams))
"""The ``ctrlLee.*`` parameters in the C's PARAM_ADD order."""
_PARAM_ORDER = ("KR_x", "KR_y", "KR_z", "KI_x", "KI_y", "KI_z", "Kw_x", "Kw_y", "Kw_z",
                "J_x", "J_y", "J_z", "Kpos_Px", "Kpos_Py", "Kpos_Pz", "Kpos_P_limit",
                "Kpos_Dx", "Kpos_Dy", "Kpos_Dz", "Kpos_D_limit", "Kpos_Ix", "Kpos_Iy",
                "Kpos_Iz", "Kpos_I_limit", "mass")
assert PARAM_NAMES == _PARAM_ORDER
LEE_DEFAULT_PARAMS = {f"ctrlLee.{n}": getattr(LeeParams(), n) for n in PARAM_NAMES}
"""``group.name`` → the C's default, for the firmware's parameter table."""
LOG_NAMES = ("KR_x", "KR_y", "KR_z", "Kw_x", "Kw_y", "Kw_z", "Kpos_Px", "Kpos_Py", "Kpos_Pz",
             "Kpos_Dx", "Kpos_Dy", "Kpos_Dz", "thrustSi", "torquex", "torquey", "torquez",
             "rpyx", "rpyy", "rpyz", "rpydx", "rpydy", "rpydz", "error_posx", "error_posy",
             "error_posz", "error_velx", "error_vely", "error_velz", "omegax", "omegay",
             "omegaz", "omegarx", "omegary", "omegarz")
"""The ``ctrlLee`` log variables in the C's LOG_ADD order (all float)."""


_ZERO_MAT: Mat = (zv(), zv(), zv())


@dataclass
class LeeState:
    """``controllerLee_t``'s memory and logged variables (float32 vectors)."""

    thrust_si: Any = ZERO
    i_error_pos: Vec = field(default_factory=zv)
    i_error_att: Vec = field(default_factory=zv)
    p_error: Vec = field(default_factory=zv)
    v_error: Vec = field(default_factory=zv)
    rpy: Vec = field(default_factory=zv)
    rpy_des: Vec = field(default_factory=zv)
    R_des: Mat = _ZERO_MAT
    """The desired rotation, kept between calls (zero before the first, as the static)."""
    omega: Vec = field(default_factory=zv)
    omega_r: Vec = field(default_factory=zv)
    u: Vec = field(default_factory=zv)

    def reset(self) -> None:
        """``controllerLeeReset``: the two integrators only."""
        self.i_error_pos = zv()
        self.i_error_att = zv()



_LOG_VECTORS = {"torque": "u", "rpyd": "rpy_des", "rpy": "rpy", "error_pos": "p_error",
                "error_vel": "v_error", "omegar": "omega_r", "omega": "omega"}


def log_value(p: LeeParams, s: LeeState, name: str) -> float:
    """One ``ctrlLee`` log variable (a name of :data:`LOG_NAMES`): the gains are the
    parameters' floats, the rest the controller's last values."""
    if name in LOG_NAMES[:12]:
        return float(F(getattr(p, name)))
    if name == "thrustSi":
        return float(s.thrust_si)
    prefix, axis = name[:-1], name[-1]
    return float(getattr(s, _LOG_VECTORS[prefix])["xyz".index(axis)])


_I16 = struct.Struct("<hhhxx")
_F4 = struct.Struct("<ffff")


@dataclass
class ForceTorqueOutput:
    """``control_t`` in ``controlModeForceTorque``: ``thrust_si`` N, torques N·m (body x, y, z).

    ``thrust``, ``roll``, ``pitch`` and ``yaw`` read the legacy members of the C's union over
    the same bytes (``stabilizer.thrust`` and the command logs read those on a drone flying Lee):
    roll and pitch are the two halves of ``thrustSi``, yaw the low half of ``torqueX``, and the
    thrust is ``torqueY``'s float."""

    thrust_si: float
    torque_x: float
    torque_y: float
    torque_z: float

    def _legacy(self) -> tuple[int, int, int]:
        raw = _F4.pack(self.thrust_si, self.torque_x, self.torque_y, self.torque_z)
        return _I16.unpack(raw[:8])

    @property
    def thrust(self) -> float:
        return self.torque_y

    @property
    def roll(self) -> float:
        return float(self._legacy()[0])

    @property
    def pitch(self) -> float:
        return float(self._legacy()[1])

    @property
    def yaw(self) -> float:
        return float(self._legacy()[2])


# -- the controller ----------------------------------------------------------------------------

def _v32(v: Any) -> Vec:
    return (F(v[0]), F(v[1]), F(v[2]))


def lee_step(p: LeeParams, s: LeeState, sp: Setpoint, pos: Any, vel: Any, quat: Any,
             gyro_dps: Any) -> ForceTorqueOutput:
    """One ``controllerLee`` call on an even tick (the caller skips odd ones, as
    ``RATE_DO_EXECUTE`` does).

    Args:
        p: the ``ctrlLee`` parameters.  s: its memory, updated in place.
        sp: the setpoint with its firmware modes (``fw_modes``; none: all disabled),
            positions m, velocities m/s, accelerations m/s², jerk m/s³, angles deg, thrust PWM.
        pos, vel: the estimate, m and m/s; quat: attitude x, y, z, w (body to world).
        gyro_dps: the filtered gyro, deg/s.
    Returns: the new force/torque output (NaN where the C's float arithmetic gives NaN).
    """
    with np.errstate(all="ignore"):
        return _step(p, s, sp, pos, vel, quat, gyro_dps)


def _step(p: LeeParams, s: LeeState, sp: Setpoint, pos: Any, vel: Any, quat: Any,
          gyro_dps: Any) -> ForceTorqueOutput:
    m = sp.fw_modes
    mode = (lambda axis: getattr(m, axis)) if m is not None else (lambda axis: StabMode.DISABLE)
    dt = DT
    mass = F(p.mass)
    qx, qy, qz, qw = (F(v) for v in quat)

    desired_yaw = ZERO
    if mode("yaw") == StabMode.VELOCITY:
        desired_yaw = DEG2RAD * (state_yaw_deg(qx, qy, qz, qw) + F(sp.yaw_rate_deg) * dt)
    elif mode("yaw") == StabMode.ABS:
        desired_yaw = DEG2RAD * F(sp.yaw_deg)
    elif mode("quat") == StabMode.ABS:
        s.rpy_des = quat2rpy(*(F(v) for v in yaw_quat(sp.yaw_deg)))
        desired_yaw = s.rpy_des[2]

    thrust_si: Any
    if StabMode.ABS in (mode("x"), mode("y"), mode("z")):
        acc = _v32(sp.acc)
        acc_d = (acc[0], acc[1], acc[2] + GRAVITY)
        lp, ld = F(p.Kpos_P_limit), F(p.Kpos_D_limit)
        pos_e = tuple(clamp(e, -lp, lp) for e in vsub(_v32(sp.pos), _v32(pos)))
        vel_e = tuple(clamp(e, -ld, ld) for e in vsub(_v32(sp.vel), _v32(vel)))
        s.i_error_pos = vadd(s.i_error_pos, vscl(dt, pos_e))  # type: ignore[arg-type]
        s.p_error, s.v_error = pos_e, vel_e  # type: ignore[assignment]
        kp = (F(p.Kpos_Px), F(p.Kpos_Py), F(p.Kpos_Pz))
        kd = (F(p.Kpos_Dx), F(p.Kpos_Dy), F(p.Kpos_Dz))
        ki = (F(p.Kpos_Ix), F(p.Kpos_Iy), F(p.Kpos_Iz))
        f_d = vadd(vadd(acc_d, vmul(kd, vel_e)),  # type: ignore[arg-type]
                    vadd(vmul(kp, pos_e), vmul(ki, s.i_error_pos)))  # type: ignore[arg-type]
        rot = quat2rotmat(qx, qy, qz, qw)
        thrust_si = mass * vdot(f_d, mvmul(rot, (ZERO, ZERO, ONE)))
        s.thrust_si = thrust_si
        if thrust_si < F(0.01):  # the accumulated errors reset while on the ground
            s.reset()
        zdes: Vec = (ZERO, ZERO, ONE)
        ydes: Vec = (ZERO, ONE, ZERO)
        if thrust_si > 0:
            zdes = vnormalize(f_d)
        zcrossx = vcross(zdes, (np.cos(desired_yaw), np.sin(desired_yaw), ZERO))
        if np.sqrt(vdot(zcrossx, zcrossx)) > 0:
            ydes = vnormalize(zcrossx)
        s.R_des = mcolumns(vcross(ydes, zdes), ydes, zdes)
    else:
        if mode("z") == StabMode.DISABLE and F(sp.thrust) < F(1000):
            s.reset()
            return ForceTorqueOutput(0.0, 0.0, 0.0, 0.0)
        thrust_si = F(sp.thrust) / F(65535) * MAX_THRUST
        # the legacy coordinate system, where pitch is inverted
        s.R_des = quat2rotmat(*rpy2quat(DEG2RAD * F(sp.roll_deg),
                                         -(DEG2RAD * F(sp.pitch_deg)), desired_yaw))

    s.rpy = quat2rpy(qx, qy, qz, qw)
    rot = quat2rotmat(qx, qy, qz, qw)
    r_des = s.R_des
    s.rpy_des = quat2rpy(*mat2quat(r_des))
    r_des_t, rot_t = mtranspose(r_des), mtranspose(rot)
    a, b = mmul(r_des_t, rot), mmul(rot_t, r_des)
    e_r = vscl(HALF, (a[2][1] - b[2][1], a[0][2] - b[0][2], a[1][0] - b[1][0]))
    s.omega = vscl(DEG2RAD, _v32(gyro_dps))
    xdes, ydes, zdes = mcolumn(r_des, 0), mcolumn(r_des, 1), mcolumn(r_des, 2)
    hw: Vec = zv()
    jerk = _v32(sp.jerk)
    if thrust_si != 0:
        hw = vscl(mass / thrust_si, vsub(jerk, vscl(vdot(zdes, jerk), zdes)))
    yaw_rate = (DEG2RAD * F(sp.yaw_rate_deg)) * vdot(zdes, (ZERO, ZERO, ONE))
    omega_des = (-vdot(hw, ydes), vdot(hw, xdes), yaw_rate)
    s.omega_r = mvmul(mmul(rot_t, r_des), omega_des)
    omega_error = vsub(s.omega, s.omega_r)
    s.i_error_att = vadd(s.i_error_att, vscl(dt, e_r))
    k_r = (F(p.KR_x), F(p.KR_y), F(p.KR_z))
    k_w = (F(p.Kw_x), F(p.Kw_y), F(p.Kw_z))
    k_i = (F(p.KI_x), F(p.KI_y), F(p.KI_z))
    inertia = (F(p.J_x), F(p.J_y), F(p.J_z))
    s.u = vadd(vadd(vneg(vmul(k_r, e_r)), vneg(vmul(k_w, omega_error))),
                vadd(vneg(vmul(k_i, s.i_error_att)), vcross(s.omega, vmul(inertia, s.omega))))
    return ForceTorqueOutput(float(thrust_si), float(s.u[0]), float(s.u[1]), float(s.u[2]))


class LeeController:
    """The Lee controller as ``stabilizer.controller`` 5 runs it: parameters, memory, and the
    500 Hz gate (``RATE_DO_EXECUTE(ATTITUDE_RATE, tick)``: the even ticks)."""

    def __init__(self, params: LeeParams | None = None) -> None:
        self.params = params or LeeParams()
        self.state = LeeState()
        self.last: ForceTorqueOutput | None = None

    def init(self) -> None:
        """``controllerLeeFirmwareInit``: the integrators reset, parameters and the rest of
        the memory (the desired rotation, the logged values) kept."""
        self.state.reset()

    def update(self, sp: Setpoint, pos: Any, vel: Any, quat: Any, gyro_dps: Any,
               tick: int) -> ForceTorqueOutput | None:
        """One stabilizer tick; None on an odd tick (``control`` left as it was)."""
        if tick % 2 != 0:
            return None
        self.last = lee_step(self.params, self.state, sp, pos, vel, quat, gyro_dps)
        return self.last

    def set_param(self, short: str, value: float) -> None:
        """Write one ``ctrlLee`` parameter (taken as sent, float32, as the C stores it)."""
        setattr(self.params, short, float(F(value)))
