"""The firmware's cascaded PID (:mod:`cfrl.control.pid`) for a batch of drones, compiled.

:class:`~cfrl.control.pid.PidController` is the reference, a scalar port checked against the
firmware's C; the kernel (:mod:`cfrl.sim.kernel`) used to run one instance per drone, in
Python, which made a calibration (a handful of candidate models per flight, tens of thousands
of 1 ms ticks) slow.  :func:`pid_ticks` runs the same update drone by drone in one compiled
loop: the stabilizer's 1 kHz gyro low-pass, the position and velocity PIDs at 100 Hz (their
20 Hz D-term filters included), the attitude and rate PIDs at 500 Hz, the mode-change and
zero-thrust re-initialisations, and the power distribution, each expression as the Python
code writes it, the yaw target's float32 rounding included (``tests/control/test_pid_fused.py``
flies both side by side).

Every drone has the same parameters (:class:`~cfrl.control.pid_params.PidParams`, the firmware
defaults in the kernel) and the same setpoint modes (one :class:`Setpoint` per tick, whose
values may differ per drone); the memory is one row per drone (:data:`MEMORY_COLUMNS`).  The
attitude PIDs' optional D filters (off in the firmware's defaults) are not compiled: a
controller with them on stays on the Python path (:func:`supported`).
"""

from __future__ import annotations

import math

import numpy as np

from cfrl.control.filters import Lpf2p
from cfrl.control.jit import njit
from cfrl.control.pid_attitude import (
    ATTITUDE_UPDATE_DT,
    PITCH_INTEGRATION_LIMIT,
    PITCH_RATE_INTEGRATION_LIMIT,
    ROLL_INTEGRATION_LIMIT,
    ROLL_RATE_INTEGRATION_LIMIT,
    YAW_INTEGRATION_LIMIT,
    YAW_RATE_INTEGRATION_LIMIT,
)
from cfrl.control.pid_core import DEFAULT_PID_INTEGRATION_LIMIT
from cfrl.control.pid_params import PidParams
from cfrl.control.pid_position import (
    POS_FILT_CUTOFF_HZ,
    POS_FILT_ENABLE,
    POS_Z_FILT_CUTOFF_HZ,
    POS_Z_FILT_ENABLE,
    POSITION_DT,
    RP_LIMIT_OVERHEAD,
    THRUST_SCALE,
    UINT16_MAX,
    VEL_FILT_CUTOFF_HZ,
    VEL_FILT_ENABLE,
    VEL_MAX_OVERHEAD,
    VEL_Z_FILT_CUTOFF_HZ,
    VEL_Z_FILT_ENABLE,
    SetpointModes,
)
from cfrl.control.power_fused import power as _power
from cfrl.geometry import RAD2DEG

PIDS = ("roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate",
        "pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z")
"""The twelve PID axes, in the order of the parameter and memory arrays."""
_ROLL, _PITCH, _YAW, _ROLL_R, _PITCH_R, _YAW_R, _PX, _PY, _PZ, _VX, _VY, _VZ = range(12)
# memory columns: each PID's previous measurement and integral, the position PIDs' D filters
_PREV = 0
_INTEG = 12
_DF1 = 24  # d1 of pos_x .. vel_z (6)
_DF2 = 30  # d2 of pos_x .. vel_z (6)
_ROLL_DES, _PITCH_DES, _YAW_DES, _ACT_THRUST, _THRUST, _CMD_R, _CMD_P, _CMD_Y, _MODES = range(36, 45)
_GYRO_D1 = 45  # the stabilizer's gyro filter, x, y, z
_GYRO_D2 = 48
MEMORY_COLUMNS = 51
"""Per-drone memory: all zero is the controller at power-on (previous modes all disabled)."""
# parameter array: kp, ki, kd, kff of each PID (48), then the limits
_P_XVEL, _P_YVEL, _P_ZVEL, _P_PLIM, _P_RLIM, _P_TBASE, _P_TMIN, _P_YAWMAX = range(48, 56)
_GYRO = Lpf2p()
_POS_F = Lpf2p(sample_hz=100.0, cutoff_hz=POS_FILT_CUTOFF_HZ)
_POS_ZF = Lpf2p(sample_hz=100.0, cutoff_hz=POS_Z_FILT_CUTOFF_HZ)
_VEL_F = Lpf2p(sample_hz=100.0, cutoff_hz=VEL_FILT_CUTOFF_HZ)
_VEL_ZF = Lpf2p(sample_hz=100.0, cutoff_hz=VEL_Z_FILT_CUTOFF_HZ)
FILTERS = np.array([[f.b0, f.b1, f.b2, f.a1, f.a2] for f in
                    (_POS_F, _POS_F, _POS_ZF, _VEL_F, _VEL_F, _VEL_ZF, _GYRO)])
"""Biquad coefficients b0, b1, b2, a1, a2: the six position/velocity D filters, the gyro's."""
D_FILTER_ON = np.array([POS_FILT_ENABLE, POS_FILT_ENABLE, POS_Z_FILT_ENABLE, VEL_FILT_ENABLE,
                        VEL_FILT_ENABLE, VEL_Z_FILT_ENABLE])
I_LIMITS = np.array([ROLL_INTEGRATION_LIMIT, PITCH_INTEGRATION_LIMIT, YAW_INTEGRATION_LIMIT,
                     ROLL_RATE_INTEGRATION_LIMIT, PITCH_RATE_INTEGRATION_LIMIT,
                     YAW_RATE_INTEGRATION_LIMIT] + [DEFAULT_PID_INTEGRATION_LIMIT] * 6)
SP_SCALARS = ("yaw_deg", "yaw_rate_deg", "roll_deg", "pitch_deg", "roll_rate_deg", "pitch_rate_deg",
              "thrust")
"""Columns of the setpoint's scalar array (as :data:`cfrl.sim.fused.SP_SCALARS`)."""


def supported(params: PidParams) -> bool:
    """Whether :func:`pid_ticks` computes what a controller with ``params`` does."""
    return not (params.att_filt_enable or params.rate_filt_enable)


def param_array(params: PidParams) -> np.ndarray:
    """The parameters :func:`pid_ticks` reads, as one float array."""
    out = []
    for name in PIDS:
        g = getattr(params, name)
        out += [g.kp, g.ki, g.kd, g.kff]
    out += [params.x_vel_max, params.y_vel_max, params.z_vel_max, params.p_limit, params.r_limit,
            float(params.thrust_base), float(params.thrust_min), params.yaw_max_delta]
    return np.array(out, dtype=np.float64)


def modes_code(m: SetpointModes) -> int:
    """The seven axis modes as one integer (0: all disabled, as at power-on)."""
    return (int(m.x) + 3 * int(m.y) + 9 * int(m.z) + 27 * int(m.roll) + 81 * int(m.pitch)
            + 243 * int(m.yaw) + 729 * int(m.quat))


@njit(cache=True, inline="always")
def _pmax(a: float, b: float) -> float:
    # Python's max(a, b): b only when b > a
    return b if b > a else a


@njit(cache=True, inline="always")
def _pmin(a: float, b: float) -> float:
    return b if b < a else a


@njit(cache=True, inline="always")
def _constrain(v: float, lo: float, hi: float) -> float:
    return _pmin(_pmax(v, lo), hi)


@njit(cache=True, inline="always")
def _wrap180(a: float) -> float:
    if a > 180.0:
        return a - 360.0
    if a < -180.0:
        return a + 360.0
    return a


@njit(cache=True, inline="always")
def _cap_angle(a: float) -> float:
    # cfrl.control.pid.cap_angle
    if (-180.0 <= a and a <= 180.0) or a != a:
        return a
    if math.isinf(a):
        return math.nan
    # math.fmod(a, 360.0), exact: the remainder of |a| (% on positive floats is fmod), a's sign
    w = abs(a) % 360.0
    if a < 0.0:
        w = -w
    if w > 180.0:
        w -= 360.0
    elif w < -180.0:
        w += 360.0
    return w


@njit(cache=True)
def _biquad(mem: np.ndarray, i: int, c1: int, c2: int, f: np.ndarray, k: int, sample: float) -> float:
    # Lpf2p.apply on floats: a non-finite delay element restarts from the sample
    d1 = mem[i, c1]
    d2 = mem[i, c2]
    d0 = sample - d1 * f[k, 3] - d2 * f[k, 4]
    if not math.isfinite(d0):
        d0 = sample
    out = d0 * f[k, 0] + d1 * f[k, 1] + d2 * f[k, 2]
    mem[i, c2] = d1
    mem[i, c1] = d0
    return out


@njit(cache=True)  # not inlined: twelve call sites would cost compile time, not speed
def _update(mem: np.ndarray, i: int, j: int, prm: np.ndarray, desired: float, measured: float,
            dt: float, yaw: bool, i_limit: float, out_limit: float, dfilt: bool,
            f: np.ndarray) -> float:
    # PidObject.update (cfrl.control.pid_core)
    kp, ki, kd, kff = prm[4 * j], prm[4 * j + 1], prm[4 * j + 2], prm[4 * j + 3]
    error = desired - measured
    if yaw:
        error = _wrap180(error)
    output = kp * error
    delta = -(measured - mem[i, _PREV + j])
    if yaw:
        delta = _wrap180(delta)
    if dfilt:
        deriv = _biquad(mem, i, _DF1 + j - _PX, _DF2 + j - _PX, f, j - _PX, delta / dt)
    else:
        deriv = delta / dt
    if math.isnan(deriv):
        deriv = 0.0
    output += kd * deriv
    integ = mem[i, _INTEG + j] + error * dt
    if i_limit != 0.0:
        integ = _constrain(integ, -i_limit, i_limit)
    mem[i, _INTEG + j] = integ
    output += ki * integ
    output += kff * desired
    if out_limit != 0.0:
        output = _constrain(output, -out_limit, out_limit)
    mem[i, _PREV + j] = measured
    return output


@njit(cache=True)
def _reset_pid(mem: np.ndarray, i: int, j: int, actual: float) -> None:
    mem[i, _PREV + j] = actual
    mem[i, _INTEG + j] = 0.0


@njit(cache=True)
def _reinitialize(mem: np.ndarray, i: int, px: float, py: float, pz: float, roll: float,
                  pitch: float, yaw: float, dfilt_on: np.ndarray) -> None:
    # controllerPidReinitialize: position PIDs from the position, velocity PIDs from 0, fresh
    # D filters, attitude PIDs from the attitude, rate PIDs from 0
    _reset_pid(mem, i, _PX, px)
    _reset_pid(mem, i, _PY, py)
    _reset_pid(mem, i, _PZ, pz)
    _reset_pid(mem, i, _VX, 0.0)
    _reset_pid(mem, i, _VY, 0.0)
    _reset_pid(mem, i, _VZ, 0.0)
    for k in range(6):
        if dfilt_on[k]:
            mem[i, _DF1 + k] = 0.0
            mem[i, _DF2 + k] = 0.0
    _reset_pid(mem, i, _ROLL, roll)
    _reset_pid(mem, i, _PITCH, pitch)
    _reset_pid(mem, i, _YAW, yaw)
    _reset_pid(mem, i, _ROLL_R, 0.0)
    _reset_pid(mem, i, _PITCH_R, 0.0)
    _reset_pid(mem, i, _YAW_R, 0.0)
    mem[i, _ROLL_DES] = roll
    mem[i, _PITCH_DES] = pitch


@njit(cache=True, inline="always")
def _sat16(v: float) -> float:
    # saturateSignedInt16
    if v > 32767.0:
        return 32767.0
    if v < -32767.0:
        return -32767.0
    return float(math.trunc(v))


@njit(cache=True, inline="always")
def _f32(x: float) -> float:
    # cfrl.control.pid_core.f32: rounded to the nearest float32, as a C float stores it
    return np.float64(np.float32(x))


@njit(cache=True, inline="always")
def _ftrunc(x: float) -> float:
    return float(math.trunc(x))


@njit(cache=True, inline="always")
def _smax(a: float, b: float) -> float:
    # ScalarOps.maximum
    return a if a > b else b


@njit(cache=True)
def pid_ticks(ticks: int, tick: np.ndarray, spp: np.ndarray, spv: np.ndarray, sps: np.ndarray,
              rows: np.ndarray, modes: np.ndarray, code: int, velocity_body: bool,
              prm: np.ndarray, filt: np.ndarray, dfilt_on: np.ndarray, i_limits: np.ndarray,
              pos: np.ndarray, vel: np.ndarray, quat: np.ndarray, gyro_raw: np.ndarray,
              mem: np.ndarray, pwm: np.ndarray) -> None:
    """``ticks`` 1 kHz stabilizer ticks of every drone's PID on one state.

    ``tick`` (N,) int64 each drone's tick counter (advanced), ``mem`` (N, 51) its memory,
    ``pwm`` (N, 4) the PWM of its last tick (both in place).  The setpoint: position ``spp``,
    velocity ``spv`` (N or 1, 3), the scalars ``sps`` (N or 1, 7) (:data:`SP_SCALARS`) with
    ``rows`` their row steps (1: per drone, 0: one for all); ``modes`` (7,) its axis modes
    (x, y, z, roll, pitch, yaw, quat: 0 disabled, 1 absolute, 2 velocity) and ``code`` those
    as :func:`modes_code`.  The state: pos m, vel m/s, quat (x, y, z, w), gyro deg/s.
    """
    n = pos.shape[0]
    adt = ATTITUDE_UPDATE_DT
    pdt = POSITION_DT
    for i in range(n):
        sp_p = spp[i * rows[0]]
        sp_v = spv[i * rows[1]]
        sc = sps[i * rows[2]]
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        x, y, z, w = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
        # legacy_rpy_deg: the estimator's closed form
        yaw_r = math.atan2(2.0 * (x * y + w * z), w * w + x * x - y * y - z * z)
        s = _pmax(-1.0, _pmin(1.0, -2.0 * (x * z - w * y)))
        pitch_r = math.asin(s)
        roll_r = math.atan2(2.0 * (y * z + w * x), w * w - x * x - y * y + z * z)
        roll, pitch, yaw = roll_r * RAD2DEG, -pitch_r * RAD2DEG, yaw_r * RAD2DEG
        yaw32 = _f32(yaw)  # state->attitude.yaw is a float
        for _ in range(ticks):
            t = tick[i]
            g0 = _biquad(mem, i, _GYRO_D1, _GYRO_D2, filt, 6, gyro_raw[i, 0])
            g1 = _biquad(mem, i, _GYRO_D1 + 1, _GYRO_D2 + 1, filt, 6, gyro_raw[i, 1])
            g2 = _biquad(mem, i, _GYRO_D1 + 2, _GYRO_D2 + 2, filt, 6, gyro_raw[i, 2])
            if code != int(mem[i, _MODES]):
                _reinitialize(mem, i, px, py, pz, roll, pitch, yaw, dfilt_on)
            mem[i, _MODES] = code
            attitude_tick = t % 2 == 0
            if attitude_tick:
                # the yaw target in float32, each step rounded as the firmware's (PidController)
                if modes[5] == 2:
                    step = _f32(_f32(sc[1]) * _f32(adt))
                    yd = _cap_angle(_f32(mem[i, _YAW_DES] + step))
                    max_delta = _f32(prm[_P_YAWMAX])
                    if max_delta != 0.0:
                        delta = _cap_angle(_f32(yd - yaw32))
                        if delta > max_delta:
                            yd = _f32(yaw32 + max_delta)
                        elif delta < -max_delta:
                            yd = _f32(yaw32 - max_delta)
                    mem[i, _YAW_DES] = yd
                elif modes[5] == 1 or modes[6] == 1:
                    mem[i, _YAW_DES] = _f32(sc[0])
                mem[i, _YAW_DES] = _cap_angle(mem[i, _YAW_DES])
            if t % 10 == 0:
                # positionController, then velocityController
                lim_x = prm[_P_XVEL] * VEL_MAX_OVERHEAD
                lim_y = prm[_P_YVEL] * VEL_MAX_OVERHEAD
                lim_z = _pmax(prm[_P_ZVEL], 0.5) * VEL_MAX_OVERHEAD
                yr = yaw * math.pi / 180.0
                cy, sy = math.cos(yr), math.sin(yr)
                tx, ty, tz = sp_p[0], sp_p[1], sp_p[2]
                tvx, tvy, tvz = sp_v[0], sp_v[1], sp_v[2]
                setp_bx = tx * cy + ty * sy
                setp_by = -tx * sy + ty * cy
                st_bx = px * cy + py * sy
                st_by = -px * sy + py * cy
                wvx, wvy, wvz = tvx, tvy, tvz
                if modes[0] == 1:
                    wvx = _update(mem, i, _PX, prm, setp_bx, st_bx, pdt, False, i_limits[_PX], lim_x,
                                  dfilt_on[0], filt)
                elif not velocity_body:
                    wvx = tvx * cy + tvy * sy
                if modes[1] == 1:
                    wvy = _update(mem, i, _PY, prm, setp_by, st_by, pdt, False, i_limits[_PY], lim_y,
                                  dfilt_on[1], filt)
                elif not velocity_body:
                    wvy = tvy * cy - tvx * sy
                if modes[2] == 1:
                    wvz = _update(mem, i, _PZ, prm, tz, pz, pdt, False, i_limits[_PZ], lim_z,
                                  dfilt_on[2], filt)
                plim, rlim = prm[_P_PLIM], prm[_P_RLIM]
                sbvx = vx * cy + vy * sy
                sbvy = -vx * sy + vy * cy
                pit = -_update(mem, i, _VX, prm, wvx, sbvx, pdt, False, i_limits[_VX],
                               plim * RP_LIMIT_OVERHEAD, dfilt_on[3], filt)
                rol = -_update(mem, i, _VY, prm, wvy, sbvy, pdt, False, i_limits[_VY],
                               rlim * RP_LIMIT_OVERHEAD, dfilt_on[4], filt)
                rol = _constrain(rol, -rlim, rlim)
                pit = _constrain(pit, -plim, plim)
                thrust_raw = _update(mem, i, _VZ, prm, wvz, vz, pdt, False, i_limits[_VZ],
                                     (UINT16_MAX // 2) / THRUST_SCALE, dfilt_on[5], filt)
                thr = thrust_raw * THRUST_SCALE + prm[_P_TBASE]
                if thr < prm[_P_TMIN]:
                    thr = prm[_P_TMIN]
                mem[i, _ACT_THRUST] = _constrain(thr, 0.0, float(UINT16_MAX))
                mem[i, _ROLL_DES] = rol
                mem[i, _PITCH_DES] = pit
            if attitude_tick:
                if modes[2] == 0:
                    mem[i, _ACT_THRUST] = sc[6]
                if modes[0] == 0 or modes[1] == 0:
                    mem[i, _ROLL_DES] = sc[2]
                    mem[i, _PITCH_DES] = sc[3]
                rr = _update(mem, i, _ROLL, prm, mem[i, _ROLL_DES], roll, adt, False,
                             i_limits[_ROLL], 0.0, False, filt)
                rp = _update(mem, i, _PITCH, prm, mem[i, _PITCH_DES], pitch, adt, False,
                             i_limits[_PITCH], 0.0, False, filt)
                ry = _update(mem, i, _YAW, prm, mem[i, _YAW_DES], yaw, adt, True,
                             i_limits[_YAW], 0.0, False, filt)
                if modes[3] == 2:
                    rr = sc[4]
                if modes[4] == 2:
                    rp = sc[5]
                mem[i, _CMD_R] = _sat16(_update(mem, i, _ROLL_R, prm, rr, g0, adt, False,
                                                i_limits[_ROLL_R], 0.0, False, filt))
                mem[i, _CMD_P] = _sat16(_update(mem, i, _PITCH_R, prm, rp, -g1, adt, False,
                                                i_limits[_PITCH_R], 0.0, False, filt))
                mem[i, _CMD_Y] = 0.0 - _sat16(_update(mem, i, _YAW_R, prm, ry, g2, adt, False,
                                                    i_limits[_YAW_R], 0.0, False, filt))
            thrust = mem[i, _ACT_THRUST]
            mem[i, _THRUST] = thrust
            if thrust == 0.0:
                mem[i, _THRUST] = 0.0
                mem[i, _CMD_R] = mem[i, _CMD_P] = mem[i, _CMD_Y] = 0.0
                _reinitialize(mem, i, px, py, pz, roll, pitch, yaw, dfilt_on)
                mem[i, _YAW_DES] = yaw32
            tick[i] = t + 1
        # the power distribution of the last tick's output (cfrl.control.power, floats)
        _power(i, mem[i, _THRUST], mem[i, _CMD_R], mem[i, _CMD_P], mem[i, _CMD_Y], pwm)

