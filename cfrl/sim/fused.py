"""The closed-loop kernel's inner loops compiled with numba: one call per physics step.

The numpy kernel (:mod:`cfrl.control.mellinger` on ``BATCH`` ops,
:class:`~cfrl.sim.numpy_backend.NumpyPhysics`) spends its time in numpy's per-call overhead:
some 400 array operations per step, each a few microseconds whatever N is.  Here the same
arithmetic runs drone by drone in one compiled loop: the Mellinger's ticks (gyro low-pass, the
500 Hz update, the power distribution) and the rigid-body step.  Every expression is the numpy
code's, operation for operation and in the same order (float64, the power distribution's
float32 sums included; numba keeps IEEE semantics, no fast-math), so the two paths agree to
the last bits but for the few sums numpy's einsum/matmul may order differently:
``tests/sim/test_fused.py`` flies both side by side.

numba is optional: without it (or with ``CFRL_NUMBA=0``) the kernel runs the numpy code.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cfrl.control import jit
from cfrl.control.filters import Lpf2p
from cfrl.control.gains import MellingerGains
from cfrl.control.jit import njit
from cfrl.control.power_fused import fmax as _max
from cfrl.control.power_fused import ftrunc as _trunc
from cfrl.control.power_fused import power as _power
from cfrl.geometry import DEG2RAD
from cfrl.model import GRAVITY
from cfrl.sim.aero import ROTOR_XY
from cfrl.sim.aero import YAW_SIGN as _YAW

AVAILABLE: bool = jit.AVAILABLE
"""Whether the kernel runs these loops (numba installed and not turned off); tests turn it off."""
GAIN_NAMES = tuple(MellingerGains().to_dict())
"""Columns of the gains array, in :class:`MellingerGains` order."""
MEL_MEMORY = ("i_error_x", "i_error_y", "i_error_z", "i_error_m_x", "i_error_m_y", "i_error_m_z",
              "prev_omega_roll", "prev_omega_pitch", "prev_setpoint_omega_roll",
              "prev_setpoint_omega_pitch")
"""Columns 0–9 of the memory array (the :class:`MellingerState` fields); 10–12 and 13–15 are the
gyro filter's two delay elements (x, y, z)."""
MEMORY_COLUMNS = len(MEL_MEMORY) + 6
SP_SCALARS = ("yaw_deg", "yaw_rate_deg", "roll_deg", "pitch_deg", "roll_rate_deg", "pitch_rate_deg",
              "thrust")
"""Columns of the setpoint's scalar array (deg, deg/s, PWM counts)."""
MODEL_NAMES = ("pwm2rpm_scale", "pwm2rpm_const", "motor_tau", "kf", "km", "arm",
               "ground_effect_coeff", "prop_radius", "drag_xy", "drag_z", "mass", "ixx", "iyy",
               "izz", "collision_half_height")
"""Columns of the per-drone model array."""

_L = Lpf2p()
LPF = np.array([_L.b0, _L.b1, _L.b2, _L.a1, _L.a2])
"""The firmware's 80 Hz gyro biquad at 1 kHz: b0, b1, b2, a1, a2."""
_DT_MEL = 1.0 / 500.0
_KP_XY, _KD_XY, _KI_XY, _IR_XY, _KP_Z, _KD_Z, _KI_Z, _IR_Z = range(8)
_KR_XY, _KW_XY, _KI_M_XY, _IR_M_XY, _KR_Z, _KW_Z, _KI_M_Z, _IR_M_Z, _KD_OMEGA, _MASS, _MASS_THRUST = \
    range(8, 19)
MODE_POSITION, MODE_MANUAL, MODE_HOLD = 0, 1, 2
ROTOR_X = np.ascontiguousarray(ROTOR_XY[:, 0])
ROTOR_Y = np.ascontiguousarray(ROTOR_XY[:, 1])
YAW_SIGN = np.ascontiguousarray(_YAW)


@njit(cache=True, inline="always")
def _min(a: float, b: float) -> float:
    """np.minimum: NaN if either is NaN."""
    if a < b or a != a:
        return a
    return b


@njit(cache=True, inline="always")
def _clip(x: float, lo: float, hi: float) -> float:
    # the batch ops' clip: np.minimum(np.maximum(x, lo), hi)
    return _min(_max(x, lo), hi)


@njit(cache=True)
def mellinger_ticks(ticks: int, tick0: int, spp: np.ndarray, spv: np.ndarray, spa: np.ndarray,
                    sps: np.ndarray, rows: np.ndarray, mode: int, yaw_rate_mode: bool,
                    thrust_given: bool, g: np.ndarray, pos: np.ndarray, vel: np.ndarray,
                    quat: np.ndarray, gyro_raw: np.ndarray, mem: np.ndarray, lpf: np.ndarray,
                    pwm: np.ndarray) -> None:
    """``ticks`` stabilizer ticks (from tick count ``tick0``) of every drone on one state.

    As :meth:`cfrl.control.stabilizer.Stabilizer.tick` with the Mellinger on ``BATCH`` ops:
    each tick filters the gyro sample (deg/s), the even ticks run the controller and the
    power distribution.  ``mem`` (N, 16) and ``pwm`` (N, 4) (the held command) are updated
    in place.  The setpoint: position ``spp``, velocity ``spv``, acceleration ``spa`` (N, 3)
    and the scalars ``sps`` (N, 7) (:data:`SP_SCALARS`), each with one row per drone or one
    row for all: ``rows`` (4,) is 1 or 0 for each, the step from one drone's row to the next.
    """
    n = pos.shape[0]
    b0, b1, b2, a1, a2 = lpf[0], lpf[1], lpf[2], lpf[3], lpf[4]
    dt = _DT_MEL
    for i in range(n):
        gf0 = 0.0
        gf1 = 0.0
        gf2 = 0.0
        for k in range(ticks):
            # the gyro biquad, all three axes (Lpf2p.apply)
            for a in range(3):
                sample = gyro_raw[i, a]
                d1 = mem[i, 10 + a]
                d2 = mem[i, 13 + a]
                d0 = sample - d1 * a1 - d2 * a2
                if not math.isfinite(d0):
                    d0 = sample
                out = d0 * b0 + d1 * b1 + d2 * b2
                mem[i, 13 + a] = d1
                mem[i, 10 + a] = d0
                if a == 0:
                    gf0 = out
                elif a == 1:
                    gf1 = out
                else:
                    gf2 = out
            if (tick0 + k) % 2 != 0:
                continue
            _mellinger_row(i, spp[i * rows[0]], spv[i * rows[1]], spa[i * rows[2]],
                           sps[i * rows[3]], mode, yaw_rate_mode, thrust_given, g, pos, vel,
                           quat, gf0, gf1, gf2, mem, pwm, dt)


@njit(cache=True, inline="always")
def _mellinger_row(i: int, sp_pos: np.ndarray, sp_vel: np.ndarray, sp_acc: np.ndarray,
                   sp: np.ndarray, mode: int, yaw_rate_mode: bool, thrust_given: bool,
                   g: np.ndarray, pos: np.ndarray, vel: np.ndarray, quat: np.ndarray,
                   gx: float, gy: float, gz: float, mem: np.ndarray, pwm: np.ndarray,
                   dt: float) -> None:
    # cfrl.control.mellinger.mellinger_step, one drone, expression for expression
    qx, qy, qz, qw = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
    rex = sp_pos[0] - pos[i, 0]
    rey = sp_pos[1] - pos[i, 1]
    rez = sp_pos[2] - pos[i, 2]
    vex = sp_vel[0] - vel[i, 0]
    vey = sp_vel[1] - vel[i, 1]
    vez = sp_vel[2] - vel[i, 2]
    iez = _clip(mem[i, 2] + rez * dt, -g[i, _IR_Z], g[i, _IR_Z])
    iex = _clip(mem[i, 0] + rex * dt, -g[i, _IR_XY], g[i, _IR_XY])
    iey = _clip(mem[i, 1] + rey * dt, -g[i, _IR_XY], g[i, _IR_XY])

    state_yaw_deg = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)) / DEG2RAD
    if yaw_rate_mode:
        desired_yaw = state_yaw_deg + sp[1] * dt
    else:
        desired_yaw = sp[0]
    zbx = 2.0 * (qx * qz + qw * qy)
    zby = 2.0 * (qy * qz - qw * qx)
    zbz = 1.0 - 2.0 * (qx * qx + qy * qy)
    if mode == MODE_MANUAL:
        r = sp[2] * DEG2RAD * 0.5
        p = -sp[3] * DEG2RAD * 0.5
        y = desired_yaw * DEG2RAD * 0.5
        cr, sr, cp, spp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
        cy, sy = math.cos(y), math.sin(y)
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
        if mode == MODE_POSITION:
            tx = g[i, _MASS] * sp_acc[0] + g[i, _KP_XY] * rex + g[i, _KD_XY] * vex + g[i, _KI_XY] * iex
            ty = g[i, _MASS] * sp_acc[1] + g[i, _KP_XY] * rey + g[i, _KD_XY] * vey + g[i, _KI_XY] * iey
            tz = (g[i, _MASS] * (sp_acc[2] + GRAVITY) + g[i, _KP_Z] * rez + g[i, _KD_Z] * vez
                  + g[i, _KI_Z] * iez)
            yaw_for_axes = desired_yaw
        else:
            tx = 0.0 * rez
            ty = 0.0 * rez
            tz = g[i, _MASS] * GRAVITY + g[i, _KP_Z] * rez + g[i, _KD_Z] * vez + g[i, _KI_Z] * iez
            yaw_for_axes = state_yaw_deg
        current_thrust = tx * zbx + ty * zby + tz * zbz
        nn = math.sqrt(tx * tx + ty * ty + tz * tz)
        zdx, zdy, zdz = tx / nn, ty / nn, tz / nn
        xcx = math.cos(yaw_for_axes * DEG2RAD)
        xcy = math.sin(yaw_for_axes * DEG2RAD)
        yx = -zdz * xcy
        yy = zdz * xcx
        yz = zdx * xcy - zdy * xcx
        nn = math.sqrt(yx * yx + yy * yy + yz * yz)
        ydx, ydy, ydz = yx / nn, yy / nn, yz / nn
        xdx = ydy * zdz - ydz * zdy
        xdy = ydz * zdx - ydx * zdz
        xdz = ydx * zdy - ydy * zdx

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

    rate_roll = gx * DEG2RAD
    rate_pitch = -gy * DEG2RAD
    rate_yaw = gz * DEG2RAD
    sp_roll = sp[4] * DEG2RAD
    sp_pitch = sp[5] * DEG2RAD
    sp_yaw = sp[1] * DEG2RAD
    ewx = sp_roll - rate_roll
    ewy = -sp_pitch - rate_pitch
    ewz = sp_yaw - rate_yaw
    err_d_roll = ((sp_roll - mem[i, 8]) - (rate_roll - mem[i, 6])) / dt
    err_d_pitch = ((-(sp_pitch - mem[i, 9])) - (rate_pitch - mem[i, 7])) / dt
    mem[i, 6] = rate_roll
    mem[i, 7] = rate_pitch
    mem[i, 8] = sp_roll
    mem[i, 9] = sp_pitch

    iemx = _clip(mem[i, 3] - erx * dt, -g[i, _IR_M_XY], g[i, _IR_M_XY])
    iemy = _clip(mem[i, 4] - ery * dt, -g[i, _IR_M_XY], g[i, _IR_M_XY])
    iemz = _clip(mem[i, 5] - erz * dt, -g[i, _IR_M_Z], g[i, _IR_M_Z])

    mx = -g[i, _KR_XY] * erx + g[i, _KW_XY] * ewx + g[i, _KI_M_XY] * iemx + g[i, _KD_OMEGA] * err_d_roll
    my = -g[i, _KR_XY] * ery + g[i, _KW_XY] * ewy + g[i, _KI_M_XY] * iemy + g[i, _KD_OMEGA] * err_d_pitch
    mz = -g[i, _KR_Z] * erz + g[i, _KW_Z] * ewz + g[i, _KI_M_Z] * iemz

    if mode == MODE_MANUAL or thrust_given:
        thrust = sp[6] + 0.0 * mx
    else:
        thrust = g[i, _MASS_THRUST] * current_thrust
    on = thrust > 0
    if on:
        roll = _trunc(_clip(mx, -32000.0, 32000.0))
        pitch = _trunc(_clip(my, -32000.0, 32000.0))
        yaw = _trunc(_clip(-mz, -32000.0, 32000.0))
        mem[i, 0], mem[i, 1], mem[i, 2] = iex, iey, iez
        mem[i, 3], mem[i, 4], mem[i, 5] = iemx, iemy, iemz
    else:
        roll = pitch = yaw = 0.0
        for c in range(6):
            mem[i, c] = 0.0
    _power(i, thrust, roll, pitch, yaw, pwm)


@njit(cache=True)
def physics_step(dt: float, pwm: np.ndarray, mp: np.ndarray, ground_effect: bool, drag: bool,
                 ext: np.ndarray, pos: np.ndarray, vel: np.ndarray, quat: np.ndarray,
                 omega: np.ndarray, rpm: np.ndarray, rotor_x: np.ndarray, rotor_y: np.ndarray,
                 yaw_sign: np.ndarray, gravity: float, pos_o: np.ndarray, vel_o: np.ndarray,
                 quat_o: np.ndarray, omega_o: np.ndarray, rpm_o: np.ndarray) -> None:
    """:meth:`cfrl.sim.numpy_backend.NumpyPhysics.step` drone by drone: the state in
    ``pos``… ``rpm`` stepped by ``dt`` s with ``pwm`` into ``pos_o``… ``rpm_o``.

    ``mp`` (N, 15) the model constants (:data:`MODEL_NAMES`), ``ext`` (N, 3) N the external
    world-frame force."""
    n = pos.shape[0]
    f = np.empty(4)
    for i in range(n):
        scale, const, tau_m = mp[i, 0], mp[i, 1], mp[i, 2]
        kf, km, arm, ge, prop = mp[i, 3], mp[i, 4], mp[i, 5], mp[i, 6], mp[i, 7]
        dxy, dz, mass = mp[i, 8], mp[i, 9], mp[i, 10]
        ixx, iyy, izz, floor_z = mp[i, 11], mp[i, 12], mp[i, 13], mp[i, 14]
        # motors: PWM -> commanded rpm (pwm_to_rpm) -> first-order lag (motor_step)
        alpha = _min(1.0, dt / tau_m) if tau_m > 0.0 else 1.0
        for j in range(4):
            pw = _min(_max(pwm[i, j], 0.0), 65535.0)
            cmd = scale * pw + const if pw > 0.0 else 0.0
            if tau_m > 0.0:
                rpm_o[i, j] = rpm[i, j] + alpha * (cmd - rpm[i, j])
            else:
                rpm_o[i, j] = cmd
        x, y, z, w = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
        r00 = 1 - 2 * (y * y + z * z)
        r01 = 2 * (x * y - w * z)
        r02 = 2 * (x * z + w * y)
        r10 = 2 * (x * y + w * z)
        r11 = 1 - 2 * (x * x + z * z)
        r12 = 2 * (y * z - w * x)
        r20 = 2 * (x * z - w * y)
        r21 = 2 * (y * z + w * x)
        r22 = 1 - 2 * (x * x + y * y)
        # rotor thrusts (aero.rotor_thrusts), torques (aero.body_torques)
        for j in range(4):
            rr = rpm_o[i, j]
            f[j] = kf * rr * rr
        if ground_effect:
            for j in range(4):
                dzj = r20 * (rotor_x[j] * arm) + r21 * (rotor_y[j] * arm)
                h = _max(pos[i, 2] + dzj, 0.01)
                q = prop / (4.0 * h)
                lv = f[j] if r22 > 0.0 else 0.0 * f[j]
                f[j] = f[j] + lv * ge * (q * q)
        tx = arm * (f[0] * rotor_y[0] + f[1] * rotor_y[1] + f[2] * rotor_y[2] + f[3] * rotor_y[3])
        ty = -arm * (f[0] * rotor_x[0] + f[1] * rotor_x[1] + f[2] * rotor_x[2] + f[3] * rotor_x[3])
        s0, s1, s2, s3 = rpm_o[i, 0], rpm_o[i, 1], rpm_o[i, 2], rpm_o[i, 3]
        tz = km * (s0 * s0 * yaw_sign[0] + s1 * s1 * yaw_sign[1] + s2 * s2 * yaw_sign[2]
                   + s3 * s3 * yaw_sign[3])
        fbx = 0.0
        fby = 0.0
        fbz = f[0] + f[1] + f[2] + f[3]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        if drag:
            vbx = r00 * vx + r10 * vy + r20 * vz
            vby = r01 * vx + r11 * vy + r21 * vz
            vbz = r02 * vx + r12 * vy + r22 * vz
            osum = (s0 + s1 + s2 + s3) * (2.0 * math.pi / 60.0)
            fbx = fbx + -dxy * osum * vbx
            fby = fby + -dxy * osum * vby
            fbz = fbz + -dz * osum * vbz
        fx = (r00 * fbx + r01 * fby + r02 * fbz) + ext[i, 0]
        fy = (r10 * fbx + r11 * fby + r12 * fbz) + ext[i, 1]
        fz = (r20 * fbx + r21 * fby + r22 * fbz) + ext[i, 2]
        fz = fz - mass * gravity
        k = dt / mass
        vx = vx + fx * k
        vy = vy + fy * k
        vz = vz + fz * k
        px = pos[i, 0] + vx * dt
        py = pos[i, 1] + vy * dt
        pz = pos[i, 2] + vz * dt
        # rates: Euler's equations with the gyroscopic term ω × (Iω)
        ox, oy, oz = omega[i, 0], omega[i, 1], omega[i, 2]
        jx, jy, jz = ox * ixx, oy * iyy, oz * izz
        gyx = oy * jz - oz * jy
        gyy = oz * jx - ox * jz
        gyz = ox * jy - oy * jx
        ox = ox + (tx - gyx) / ixx * dt
        oy = oy + (ty - gyy) / iyy * dt
        oz = oz + (tz - gyz) / izz * dt
        # attitude: the exponential map of the world-frame rate (quat_integrate)
        wx = r00 * ox + r01 * oy + r02 * oz
        wy = r10 * ox + r11 * oy + r12 * oz
        wz = r20 * ox + r21 * oy + r22 * oz
        angle = math.sqrt(wx * wx + wy * wy + wz * wz) * dt
        half = 0.5 * angle
        if angle > 1e-12:
            kk = math.sin(half) / (angle / dt)
        else:
            kk = 0.5 * dt
        ddx, ddy, ddz = wx * kk, wy * kk, wz * kk
        dw = math.cos(half)
        qx = dw * x + ddx * w + ddy * z - ddz * y
        qy = dw * y - ddx * z + ddy * w + ddz * x
        qz = dw * z + ddx * y - ddy * x + ddz * w
        qw = dw * w - ddx * x - ddy * y - ddz * z
        nq = math.sqrt(((qx * qx + qy * qy) + qz * qz) + qw * qw)
        qx, qy, qz, qw = qx / nq, qy / nq, qz / nq, qw / nq
        if pz < floor_z:
            # resting on the floor (NumpyPhysics._ground_contact): stopped, level, yaw kept
            pz = floor_z
            vx = vy = vz = 0.0
            ox = oy = oz = 0.0
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            qx, qy, qz, qw = 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)
        pos_o[i, 0], pos_o[i, 1], pos_o[i, 2] = px, py, pz
        vel_o[i, 0], vel_o[i, 1], vel_o[i, 2] = vx, vy, vz
        omega_o[i, 0], omega_o[i, 1], omega_o[i, 2] = ox, oy, oz
        quat_o[i, 0], quat_o[i, 1], quat_o[i, 2], quat_o[i, 3] = qx, qy, qz, qw


def model_array(params: Any, n: int) -> np.ndarray:
    """The model constants of ``n`` drones as an (N, 15) array (one :class:`CF2X` for all, or a
    :class:`~cfrl.sim.model_batch.ModelBatch` of (N, 1) columns)."""
    out = np.empty((n, len(MODEL_NAMES)))
    for c, name in enumerate(MODEL_NAMES):
        out[:, c] = np.reshape(np.asarray(getattr(params, name), dtype=float), (-1,))
    return out



@njit(cache=True)
def track_steps(steps: int, ticks: int, tick0: int, ref_p: np.ndarray, ref_v: np.ndarray,
                ref_a: np.ndarray, sps: np.ndarray, mode: int, yaw_rate_mode: bool,
                thrust_given: bool, g: np.ndarray, mem: np.ndarray, lpf: np.ndarray, held: np.ndarray,
                rad2deg: float, dt: float, mp: np.ndarray, ground_effect: bool, drag: bool,
                ext: np.ndarray, pos: np.ndarray, vel: np.ndarray, quat: np.ndarray,
                omega: np.ndarray, rpm: np.ndarray, rotor_x: np.ndarray, rotor_y: np.ndarray,
                yaw_sign: np.ndarray, gravity: float, out_pos: np.ndarray) -> int:
    """``steps`` physics steps of the closed loop in one call, step k's setpoint the position
    ``ref_p[k]`` m, velocity ``ref_v[k]`` m/s and acceleration ``ref_a[k]`` m/s² (1, 3) rows
    shared by every drone (the scalars ``sps`` (1, 7)).

    Each step is :meth:`cfrl.sim.kernel.ClosedLoop.command` then
    :meth:`~cfrl.sim.kernel.ClosedLoop.step` with the PWM through ``np.nan_to_num``, as a
    Python loop over those calls flies it: :func:`mellinger_ticks` from tick ``tick0 + k *
    ticks`` on the gyro in deg/s (``omega * rad2deg``), then :func:`physics_step`.  The state
    arrays (N, ·) are stepped in place (the controller memory ``mem`` and the held PWM
    ``held`` too) and the position after step k goes to ``out_pos[k]`` (N, 3) m.  Returns the
    number of steps flown."""
    n = pos.shape[0]
    rows = np.zeros(4, dtype=np.int64)
    gyro = np.empty((n, 3))
    pwm = np.empty((n, 4))
    pos_o, vel_o, quat_o = np.empty_like(pos), np.empty_like(vel), np.empty_like(quat)
    omega_o, rpm_o = np.empty_like(omega), np.empty_like(rpm)
    big = np.finfo(np.float64).max
    for k in range(steps):
        for i in range(n):
            for a in range(3):
                gyro[i, a] = omega[i, a] * rad2deg
        mellinger_ticks(ticks, tick0 + k * ticks, ref_p[k:k + 1], ref_v[k:k + 1], ref_a[k:k + 1],
                        sps, rows, mode, yaw_rate_mode, thrust_given, g, pos, vel, quat, gyro, mem,
                        lpf, held)
        for i in range(n):
            for j in range(4):
                v = held[i, j]  # np.nan_to_num: NaN to 0, ±inf to the largest finite float
                if v != v:
                    v = 0.0
                elif v == math.inf:
                    v = big
                elif v == -math.inf:
                    v = -big
                pwm[i, j] = v
        physics_step(dt, pwm, mp, ground_effect, drag, ext, pos, vel, quat, omega, rpm, rotor_x,
                     rotor_y, yaw_sign, gravity, pos_o, vel_o, quat_o, omega_o, rpm_o)
        pos[...] = pos_o
        vel[...] = vel_o
        quat[...] = quat_o
        omega[...] = omega_o
        rpm[...] = rpm_o
        out_pos[k] = pos
    return steps
