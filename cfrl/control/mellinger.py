"""A port of the Crazyflie firmware's Mellinger controller (``controller_mellinger.c``).

It follows the firmware's conventions exactly rather than a textbook Mellinger: fixed
dt 0.002 s at 500 Hz, integrators updated before use, eR = vee(R_desᵀR − RᵀR_des) with no ½,
the legacy pitch sign, kd_omega_rp on the change of body rate (previous rate 0 on the first
call), int16 torques clamped to ±32000 and truncated toward zero, yaw = −M.z.

The same code runs one drone on Python floats (``ops=SCALAR``) and N drones on numpy arrays
(``ops=BATCH``); gains may be floats or per-drone arrays of shape (N,).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cfrl.control.gains import MellingerGains
from cfrl.control.ops import SCALAR, ScalarOps
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.geometry import DEG2RAD, yaw_from_quat
from cfrl.model import GRAVITY

ATTITUDE_RATE_HZ = 500
DT = 1.0 / ATTITUDE_RATE_HZ


@dataclass
class MellingerState:
    """The controller's memory (``controllerMellinger_t`` helper variables)."""

    i_error_x: Any = 0.0
    i_error_y: Any = 0.0
    i_error_z: Any = 0.0
    i_error_m_x: Any = 0.0
    i_error_m_y: Any = 0.0
    i_error_m_z: Any = 0.0
    prev_omega_roll: Any = 0.0
    prev_omega_pitch: Any = 0.0
    prev_setpoint_omega_roll: Any = 0.0
    prev_setpoint_omega_pitch: Any = 0.0
    z_axis_desired: Any = (0.0, 0.0, 0.0)
    """The desired body z axis of the last update (logged as ``ctrlMel.zdx/zdy/zdz``)."""

    def reset_integrators(self) -> None:
        """``controllerMellingerReset``: integrators only, as the firmware does."""
        z = self.i_error_x * 0.0
        self.i_error_x = self.i_error_y = self.i_error_z = z
        self.i_error_m_x = self.i_error_m_y = self.i_error_m_z = z


@dataclass
class ControlOutput:
    """``control_t`` in legacy mode: thrust in PWM counts, torques in int16 units."""

    thrust: Any
    roll: Any
    pitch: Any
    yaw: Any


def mellinger_step(
    g: MellingerGains | Any,
    s: MellingerState,
    sp: Setpoint,
    pos: Any,
    vel: Any,
    quat: Any,
    gyro_dps: Any,
    ops: ScalarOps | Any = SCALAR,
) -> ControlOutput:
    """One 500 Hz update.

    Args:
        g: gains (floats, or per-drone arrays for a batch).
        s: controller memory, updated in place.
        sp: setpoint (positions m, velocities m/s, angles deg).
        pos: estimated position, m; vel: estimated velocity, m/s.
        quat: attitude quaternion x, y, z, w (body to world).
        gyro_dps: body rates from the gyro, deg/s (x forward, y left, z up).
        ops: :data:`~cfrl.control.ops.SCALAR` or :data:`~cfrl.control.ops.BATCH`.
    """
    c = ops.col
    dt = DT
    qx, qy, qz, qw = c(quat, 0), c(quat, 1), c(quat, 2), c(quat, 3)

    spx, spy, spz = c(sp.pos, 0), c(sp.pos, 1), c(sp.pos, 2)
    rex = spx - c(pos, 0)
    rey = spy - c(pos, 1)
    rez = spz - c(pos, 2)
    vex = c(sp.vel, 0) - c(vel, 0)
    vey = c(sp.vel, 1) - c(vel, 1)
    vez = c(sp.vel, 2) - c(vel, 2)

    s.i_error_z = ops.clip(s.i_error_z + rez * dt, -g.i_range_z, g.i_range_z)
    s.i_error_x = ops.clip(s.i_error_x + rex * dt, -g.i_range_xy, g.i_range_xy)
    s.i_error_y = ops.clip(s.i_error_y + rey * dt, -g.i_range_xy, g.i_range_xy)

    # state->attitude.yaw, degrees, from the quaternion
    state_yaw_deg = yaw_from_quat(qx, qy, qz, qw, ops.atan2) / DEG2RAD
    if sp.yaw_rate_mode:
        desired_yaw = state_yaw_deg + sp.yaw_rate_deg * dt
    else:
        desired_yaw = sp.yaw_deg

    # z_B: third column of R(q)
    zbx = 2.0 * (qx * qz + qw * qy)
    zby = 2.0 * (qy * qz - qw * qx)
    zbz = 1.0 - 2.0 * (qx * qx + qy * qy)

    if sp.mode == Mode.MANUAL:
        # attitude-only: R_cmd from (roll, -pitch, yaw) in the firmware's rpy2quat convention
        r = sp.roll_deg * DEG2RAD * 0.5
        p = -sp.pitch_deg * DEG2RAD * 0.5
        y = desired_yaw * DEG2RAD * 0.5
        cr, sr, cp, spp, cy, sy = ops.cos(r), ops.sin(r), ops.cos(p), ops.sin(p), ops.cos(y), ops.sin(y)
        cw = cr * cp * cy + sr * spp * sy
        cx = sr * cp * cy - cr * spp * sy
        cyq = cr * spp * cy + sr * cp * sy
        cz = cr * cp * sy - sr * spp * cy
        xdx = 1.0 - 2.0 * (cyq * cyq + cz * cz)
        xdy = 2.0 * (cx * cyq + cw * cz)
        xdz = 2.0 * (cx * cz - cw * cyq)
        ydx = 2.0 * (cx * cyq - cw * cz)
        ydy = 1.0 - 2.0 * (cx * cx + cz * cz)
        ydz = 2.0 * (cyq * cz + cw * cx)
        zdx = 2.0 * (cx * cz + cw * cyq)
        zdy = 2.0 * (cyq * cz - cw * cx)
        zdz = 1.0 - 2.0 * (cx * cx + cyq * cyq)
        current_thrust = 0.0 * zbz
    else:
        if sp.mode == Mode.POSITION:
            tx = g.mass * c(sp.acc, 0) + g.kp_xy * rex + g.kd_xy * vex + g.ki_xy * s.i_error_x
            ty = g.mass * c(sp.acc, 1) + g.kp_xy * rey + g.kd_xy * vey + g.ki_xy * s.i_error_y
            tz = (g.mass * (c(sp.acc, 2) + GRAVITY) + g.kp_z * rez + g.kd_z * vez
                  + g.ki_z * s.i_error_z)
            yaw_for_axes = desired_yaw
        else:  # the firmware's "unknown combination": hold z, level out, keep yaw
            tx = 0.0 * rez
            ty = 0.0 * rez
            tz = g.mass * GRAVITY + g.kp_z * rez + g.kd_z * vez + g.ki_z * s.i_error_z
            yaw_for_axes = state_yaw_deg
        current_thrust = tx * zbx + ty * zby + tz * zbz
        n = ops.sqrt(tx * tx + ty * ty + tz * tz)
        zdx, zdy, zdz = tx / n, ty / n, tz / n
        xcx = ops.cos(yaw_for_axes * DEG2RAD)
        xcy = ops.sin(yaw_for_axes * DEG2RAD)
        # y_B_des = normalize(z_des × x_c)
        yx = -zdz * xcy
        yy = zdz * xcx
        yz = zdx * xcy - zdy * xcx
        n = ops.sqrt(yx * yx + yy * yy + yz * yz)
        ydx, ydy, ydz = yx / n, yy / n, yz / n
        # x_B_des = y_des × z_des
        xdx = ydy * zdz - ydz * zdy
        xdy = ydz * zdx - ydx * zdz
        xdz = ydx * zdy - ydy * zdx

    s.z_axis_desired = (zdx, zdy, zdz)
    # eR = vee(R_desᵀR − RᵀR_des), the firmware's closed form
    x, y, z, w = qx, qy, qz, qw
    x2, y2, z2 = x * x, y * y, z * z
    erx = ((-1.0 + 2.0 * x2 + 2.0 * y2) * ydz + zdy
           - 2.0 * (x * ydx * z + y * ydy * z - x * y * zdx + x2 * zdy + z2 * zdy - y * z * zdz)
           + 2.0 * w * (-(y * ydx) - z * zdx + x * (ydy + zdz)))
    ery = (xdz - zdx
           - 2.0 * (x2 * xdz + y * (xdz * y - xdy * z) - (y2 + z2) * zdx
                    + x * (-(xdx * z) + y * zdy + z * zdz)
                    + w * (x * xdy + z * zdy - y * (xdx + zdz))))
    erz = (ydx - 2.0 * (y * (x * xdx + y * ydx - x * ydy) + w * (x * xdz + y * ydz))
           + 2.0 * (-(xdz * y) + w * (xdx + ydy) + x * ydz) * z
           - 2.0 * ydx * z2 + xdy * (-1.0 + 2.0 * x2 + 2.0 * z2))
    ery = -ery

    rate_roll = c(gyro_dps, 0) * DEG2RAD
    rate_pitch = -c(gyro_dps, 1) * DEG2RAD
    rate_yaw = c(gyro_dps, 2) * DEG2RAD
    sp_roll = sp.roll_rate_deg * DEG2RAD
    sp_pitch = sp.pitch_rate_deg * DEG2RAD
    sp_yaw = sp.yaw_rate_deg * DEG2RAD
    ewx = sp_roll - rate_roll
    ewy = -sp_pitch - rate_pitch
    ewz = sp_yaw - rate_yaw
    err_d_roll = ((sp_roll - s.prev_setpoint_omega_roll) - (rate_roll - s.prev_omega_roll)) / dt
    err_d_pitch = ((-(sp_pitch - s.prev_setpoint_omega_pitch))
                   - (rate_pitch - s.prev_omega_pitch)) / dt
    s.prev_omega_roll = rate_roll
    s.prev_omega_pitch = rate_pitch
    s.prev_setpoint_omega_roll = sp_roll
    s.prev_setpoint_omega_pitch = sp_pitch

    s.i_error_m_x = ops.clip(s.i_error_m_x - erx * dt, -g.i_range_m_xy, g.i_range_m_xy)
    s.i_error_m_y = ops.clip(s.i_error_m_y - ery * dt, -g.i_range_m_xy, g.i_range_m_xy)
    s.i_error_m_z = ops.clip(s.i_error_m_z - erz * dt, -g.i_range_m_z, g.i_range_m_z)

    mx = -g.kR_xy * erx + g.kw_xy * ewx + g.ki_m_xy * s.i_error_m_x + g.kd_omega_rp * err_d_roll
    my = -g.kR_xy * ery + g.kw_xy * ewy + g.ki_m_xy * s.i_error_m_y + g.kd_omega_rp * err_d_pitch
    mz = -g.kR_z * erz + g.kw_z * ewz + g.ki_m_z * s.i_error_m_z

    # the firmware takes the setpoint's thrust whenever z is disabled (MANUAL, rate-mode
    # manual setpoints, a STOP), the position loop's otherwise
    if sp.mode == Mode.MANUAL or sp.thrust_given:
        thrust = sp.thrust + 0.0 * mx
    else:
        thrust = g.massThrust * current_thrust

    on = thrust > 0
    roll = ops.where(on, ops.trunc(ops.clip(mx, -32000.0, 32000.0)), 0.0)
    pitch = ops.where(on, ops.trunc(ops.clip(my, -32000.0, 32000.0)), 0.0)
    yaw = ops.where(on, ops.trunc(ops.clip(-mz, -32000.0, 32000.0)), 0.0)
    # The firmware resets the integrators whenever the thrust is not positive.
    for name in ("i_error_x", "i_error_y", "i_error_z",
                 "i_error_m_x", "i_error_m_y", "i_error_m_z"):
        setattr(s, name, ops.where(on, getattr(s, name), 0.0))
    return ControlOutput(thrust=thrust, roll=roll, pitch=pitch, yaw=yaw)


def position_loop_axes(g: MellingerGains) -> tuple[tuple[float, float, float], ...]:
    """The position loop's gains per axis (x, y, z) as :func:`mellinger_step` applies them,
    ``(kp, kd, ki, i_range)``: the ``_xy`` gains on x and y, the ``_z`` gains on z.

    Per axis the loop's force is ``m·a_sp + kp·e + kd·ė + ki·I`` (plus ``m·g`` on z), N, with
    ``e`` the position error (m), ``ė`` the velocity error (m/s) and ``I = clip(I + e·DT,
    ±i_range)`` (m·s) updated before use.  For code that must agree with that loop without
    running it (setpoint shaping).
    """
    return ((g.kp_xy, g.kp_xy, g.kp_z), (g.kd_xy, g.kd_xy, g.kd_z), (g.ki_xy, g.ki_xy, g.ki_z),
            (g.i_range_xy, g.i_range_xy, g.i_range_z))
