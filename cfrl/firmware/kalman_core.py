"""A port of the firmware's 9-state error-state Kalman filter (``kalman_core.c``, 2026.08).

State ``S``: position X Y Z (world, m), velocity PX PY PZ (*body* frame, m/s) and the
attitude error D0 D1 D2 (rad, zero between updates); the attitude itself is the quaternion
``q`` (w, x, y, z) and its rotation matrix ``R`` (body to world); ``P`` the 9×9 covariance.
Everything is float32, as on the STM32, so the port can be held to the C
(``bench/kalman_crosscheck.py``): numpy float32 scalars for the scalar arithmetic (each
operation rounds as the C's does) and float32 matrix products (summation order, hence the
last bit, may differ from CMSIS's ``arm_mat_mult_f32``).  The firmware's CMSIS sine, cosine
and square root are taken as the correctly rounded float32 ones.

Units at this boundary are the core's: acceleration m/s², gyro rad/s (the averaging and unit
conversion of ``estimator_kalman.c`` live in :mod:`cfrl.firmware.kalman_estimator`), except
:meth:`KalmanCore.externalize`, which returns the acceleration in g as ``state_t`` holds it.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from typing import Any

import numpy as np

F32 = np.float32
USE_JIT: bool | None = None
"""Run the compiled kernels (:mod:`cfrl.firmware.kalman_jit`) rather than the numpy code:
numba installed and not turned off (``CFRL_NUMBA=0``); both are held to the C.  None: decided
at the filter's first use (:func:`kernels`), so that importing the simulated firmware, which
mostly flies the noise model, does not load numba (about a second of every start)."""
DIM = 9
X, Y, Z, PX, PY, PZ, D0, D1, D2 = range(DIM)


def kernels() -> Any:
    """:mod:`cfrl.firmware.kalman_jit` when the compiled kernels run (:data:`USE_JIT`), else
    None (the numpy code)."""
    global USE_JIT
    if USE_JIT is False:
        return None
    from cfrl.firmware import kalman_jit

    if USE_JIT is None:
        USE_JIT = kalman_jit.AVAILABLE
    return kalman_jit if USE_JIT else None
GRAVITY = F32(9.81)  # physicalConstants.h GRAVITY_MAGNITUDE
MAX_COVARIANCE = F32(100.0)
MIN_COVARIANCE = F32(1e-6)
EPS = F32(1e-6)
_MAX_F, _MIN_F = float(MAX_COVARIANCE), float(MIN_COVARIANCE)
_HALF = F32(0.5)
_EYE = np.eye(DIM, dtype=F32)


@dataclass
class KalmanParams:
    """``kalmanCoreParams_t`` with the defaults of ``kalman_core_params_defaults.h`` (cf2,
    not the general-purpose build): std devs m, m/s, rad; process noise per the firmware's
    ``addProcessNoiseDt``; drag 1/s; centre of pressure m (body)."""

    std_initial_position_xy: float = 100.0
    std_initial_position_z: float = 1.0
    std_initial_velocity: float = 0.01
    std_initial_attitude_rollpitch: float = 0.01
    std_initial_attitude_yaw: float = 0.01
    proc_noise_acc_xy: float = 0.5
    proc_noise_acc_z: float = 1.0
    proc_noise_vel: float = 0.0
    proc_noise_pos: float = 0.0
    proc_noise_att: float = 0.0
    meas_noise_baro: float = 2.0
    meas_noise_gyro_rollpitch: float = 0.1
    meas_noise_gyro_yaw: float = 0.1
    initial_x: float = 0.0
    initial_y: float = 0.0
    initial_z: float = 0.0
    initial_yaw: float = 0.0
    attitude_reversion: float = 0.001
    drag_b_x: float = 0.0
    drag_b_y: float = 0.0
    drag_b_z: float = 0.0
    cop_x: float = 0.0
    cop_y: float = 0.0
    cop_z: float = 0.0


def _f(x: float) -> np.float32:
    return F32(x)


def _bound(p: np.ndarray) -> np.ndarray:
    """The firmware's covariance clamp after symmetrisation: NaN or above the maximum → the
    maximum (any element), diagonal below the minimum → the minimum."""
    if not p.max() <= MAX_COVARIANCE:  # NaN fails the comparison too
        p[np.isnan(p) | (p > MAX_COVARIANCE)] = MAX_COVARIANCE
    d = np.diagonal(p)
    if d.min() < MIN_COVARIANCE:
        idx = np.flatnonzero(d < MIN_COVARIANCE)
        p[idx, idx] = MIN_COVARIANCE
    return p


def _rotate_quat(q: np.ndarray, v0: np.float32, v1: np.float32, v2: np.float32) -> list[np.float32]:
    """``q`` (w, x, y, z) rotated by the rotation vector ``v`` (rad), not yet normalised."""
    angle = F32(math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)) + EPS
    half = angle / F32(2.0)
    ca, sa = F32(math.cos(half)), F32(math.sin(half))
    dq = (ca, sa * v0 / angle, sa * v1 / angle, sa * v2 / angle)
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return [dq[0] * q0 - dq[1] * q1 - dq[2] * q2 - dq[3] * q3,
            dq[1] * q0 + dq[0] * q1 + dq[3] * q2 - dq[2] * q3,
            dq[2] * q0 - dq[3] * q1 + dq[0] * q2 + dq[1] * q3,
            dq[3] * q0 + dq[2] * q1 - dq[1] * q2 + dq[0] * q3]


def _store_normalised(q: np.ndarray, t: list[np.float32]) -> None:
    norm = F32(math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2] + t[3] * t[3])) + EPS
    for i in range(4):
        q[i] = t[i] / norm


def _attitude_rotation(d0: np.float32, d1: np.float32, d2: np.float32) -> np.ndarray:
    """The second-order covariance rotation block for a small rotation (half-angles ``d``)."""
    two = F32(2.0)
    return np.array([
        [1 - d1 * d1 / two - d2 * d2 / two, d2 + d0 * d1 / two, -d1 + d0 * d2 / two],
        [-d2 + d0 * d1 / two, 1 - d0 * d0 / two - d2 * d2 / two, d0 + d1 * d2 / two],
        [d1 + d0 * d2 / two, -d0 + d1 * d2 / two, 1 - d0 * d0 / two - d1 * d1 / two],
    ], dtype=F32)


def _process_noise(p: KalmanParams, dt: np.float32) -> np.ndarray:
    """``addProcessNoiseDt``'s additions to the diagonal for a time step ``dt`` (s)."""
    acc_xy, acc_z = _f(p.proc_noise_acc_xy), _f(p.proc_noise_acc_z)
    vel, pos, att = _f(p.proc_noise_vel), _f(p.proc_noise_pos), _f(p.proc_noise_att)
    pxy = acc_xy * dt * dt + vel * dt + pos
    pz = acc_z * dt * dt + vel * dt + pos
    vxy = acc_xy * dt + vel
    vz = acc_z * dt + vel
    arp = _f(p.meas_noise_gyro_rollpitch) * dt + att
    ay = _f(p.meas_noise_gyro_yaw) * dt + att
    return np.array([pxy * pxy, pxy * pxy, pz * pz, vxy * vxy, vxy * vxy, vz * vz,
                     arp * arp, arp * arp, ay * ay], dtype=F32)


class KalmanCore:
    """``kalmanCoreData_t`` and the functions of ``kalman_core.c`` that act on it."""

    def __init__(self, params: KalmanParams, now_ms: int) -> None:
        self.S = np.zeros(DIM, dtype=F32)
        self.q = np.zeros(4, dtype=F32)
        self.R = np.eye(3, dtype=F32)
        self._P = np.zeros((DIM, DIM), dtype=F32)
        self._pending_diag: list[float] | None = None
        self.initial_q = np.zeros(4, dtype=F32)
        self.is_updated = False
        self.last_prediction_ms = now_ms
        self.last_process_noise_ms = now_ms
        self.baro_reference_height = F32(0.0)
        self._symmetric = True
        """P is exactly symmetric and within its bounds (false after a prediction)."""
        self.version = 0
        """Counts the changes of S, q and R (what :meth:`externalize` reads)."""
        self.diag: list[float] | None = None
        """P's diagonal after the last process noise (None once P changed since)."""
        self._dt_cache: dict[int, np.float32] = {}
        self._noise_key: tuple[float, ...] = ()
        self._noise_add = np.zeros(DIM, dtype=F32)
        self._noise_add_list = [0.0] * DIM
        self.init(params, now_ms)

    def init(self, p: KalmanParams, now_ms: int) -> None:
        """``kalmanCoreInit``: at the initial position, level, at the initial yaw, at rest."""
        self.version += 1
        self.S[:] = 0
        self.S[X], self.S[Y], self.S[Z] = _f(p.initial_x), _f(p.initial_y), _f(p.initial_z)
        half = _f(p.initial_yaw) / F32(2)
        self.initial_q[:] = (F32(math.cos(half)), 0.0, 0.0, F32(math.sin(half)))
        self.q[:] = self.initial_q
        self.R[:] = np.eye(3, dtype=F32)
        self.P[:] = 0
        for idx, sd in ((X, p.std_initial_position_xy), (Y, p.std_initial_position_xy),
                        (Z, p.std_initial_position_z), (PX, p.std_initial_velocity),
                        (PY, p.std_initial_velocity), (PZ, p.std_initial_velocity),
                        (D0, p.std_initial_attitude_rollpitch),
                        (D1, p.std_initial_attitude_rollpitch),
                        (D2, p.std_initial_attitude_yaw)):
            self.P[idx, idx] = _f(sd) * _f(sd)
        self.baro_reference_height = F32(0.0)
        self._symmetric = False  # the initial xy variance is above the bound until clamped
        self.diag = None
        self.is_updated = False
        self.last_prediction_ms = now_ms
        self.last_process_noise_ms = now_ms

    # -- prediction ----------------------------------------------------------------------
    def predict(self, p: KalmanParams, acc: tuple[np.float32, np.float32, np.float32],
                gyro: tuple[np.float32, np.float32, np.float32], now_ms: int,
                flying: bool) -> None:
        """``kalmanCorePredict``: ``acc`` m/s² and ``gyro`` rad/s (body, float32), the time
        step since the last prediction.  In flight the accelerometer only gives thrust along
        body z (and drag acts); on the ground any direction, and the attitude reverts slowly
        to the initial one (``attitudeReversion``)."""
        dt = F32(now_ms - self.last_prediction_ms) / F32(1000.0)
        self._predict_dt(p, acc, gyro, dt, flying)
        self.last_prediction_ms = now_ms

    def _predict_dt(self, p: KalmanParams, acc: tuple[np.float32, np.float32, np.float32],
                    gyro: tuple[np.float32, np.float32, np.float32], dt: np.float32,
                    flying: bool) -> None:
        jit = kernels()
        if jit is not None:
            par = np.array((p.drag_b_x, p.drag_b_y, p.drag_b_z, p.cop_x, p.cop_y, p.cop_z,
                            p.attitude_reversion), dtype=F32)
            P = self.P
            jit.predict(self.S, self.q, self.R, P, self.initial_q, par,
                               np.array(acc, dtype=F32), np.array(gyro, dtype=F32), F32(dt),
                               flying)
            self._symmetric = False
            self.diag = None
            self.is_updated = True
            self.version += 1
            return
        S, R = self.S, self.R
        ax, ay, az = acc
        gx, gy, gz = gyro
        dt2 = dt * dt
        A = np.eye(DIM, dtype=F32)
        # position from body-frame velocity and from the attitude error
        A[0:3, 3:6] = R * dt
        spx, spy, spz = S[PX], S[PY], S[PZ]
        for i in range(3):
            A[i, D0] = (spy * R[i, 2] - spz * R[i, 1]) * dt
            A[i, D1] = (-spx * R[i, 2] + spz * R[i, 0]) * dt
            A[i, D2] = (spx * R[i, 1] - spy * R[i, 0]) * dt
        # body velocity from body velocity (drag only in flight)
        if flying:
            A[PX, PX] = 1 - dt * _f(p.drag_b_x)
            A[PY, PY] = 1 - dt * _f(p.drag_b_y)
            A[PZ, PZ] = 1 - dt * _f(p.drag_b_z)
        A[PY, PX], A[PZ, PX] = -gz * dt, gy * dt
        A[PX, PY], A[PZ, PY] = gz * dt, -gx * dt
        A[PX, PZ], A[PY, PZ] = -gy * dt, gx * dt
        # body velocity from the attitude error (gravity)
        g = GRAVITY
        A[PX, D0], A[PY, D0], A[PZ, D0] = 0, -g * R[2, 2] * dt, g * R[2, 1] * dt
        A[PX, D1], A[PY, D1], A[PZ, D1] = g * R[2, 2] * dt, 0, -g * R[2, 0] * dt
        A[PX, D2], A[PY, D2], A[PZ, D2] = -g * R[2, 1] * dt, g * R[2, 0] * dt, 0
        two = F32(2.0)
        A[6:9, 6:9] = _attitude_rotation(gx * dt / two, gy * dt / two, gz * dt / two)
        self.P = (A @ self.P) @ A.T
        self._symmetric = False

        if flying:
            dx = spx * dt
            dy = spy * dt
            dz = spz * dt + az * dt2 / two
        else:
            dx = spx * dt + ax * dt2 / two
            dy = spy * dt + ay * dt2 / two
            dz = spz * dt + az * dt2 / two
        S[X] += R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz
        S[Y] += R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz
        S[Z] += R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz - g * dt2 / two
        if flying:
            vcx = spx + gy * _f(p.cop_z) - gz * _f(p.cop_y)
            vcy = spy + gz * _f(p.cop_x) - gx * _f(p.cop_z)
            vcz = spz + gx * _f(p.cop_y) - gy * _f(p.cop_x)
            S[PX] += dt * (gz * spy - gy * spz - g * R[2, 0] - _f(p.drag_b_x) * vcx)
            S[PY] += dt * (-gz * spx + gx * spz - g * R[2, 1] - _f(p.drag_b_y) * vcy)
            S[PZ] += dt * (az + gy * spx - gx * spy - g * R[2, 2] - _f(p.drag_b_z) * vcz)
        else:
            S[PX] += dt * (ax + gz * spy - gy * spz - g * R[2, 0])
            S[PY] += dt * (ay - gz * spx + gx * spz - g * R[2, 1])
            S[PZ] += dt * (az + gy * spx - gx * spy - g * R[2, 2])

        t = _rotate_quat(self.q, dt * gx, dt * gy, dt * gz)
        if not flying:
            rev = _f(p.attitude_reversion)
            keep = F32(1.0) - rev
            t = [keep * t[i] + rev * self.initial_q[i] for i in range(4)]
        _store_normalised(self.q, t)
        self.is_updated = True
        self.version += 1

    def add_process_noise(self, p: KalmanParams, now_ms: int) -> None:
        """``kalmanCoreAddProcessNoise``: the process noise of the time since the last call."""
        dt_ms = now_ms - self.last_process_noise_ms
        if dt_ms > 0:
            dt = self._dt_cache.get(dt_ms)
            if dt is None:
                dt = self._dt_cache.setdefault(dt_ms, F32(dt_ms) / F32(1000.0))
            self._process_noise_dt(p, dt)
            self.last_process_noise_ms = now_ms

    def _process_noise_dt(self, p: KalmanParams, dt: np.float32) -> None:
        key = (float(dt), p.proc_noise_acc_xy, p.proc_noise_acc_z, p.proc_noise_vel,
               p.proc_noise_pos, p.proc_noise_att, p.meas_noise_gyro_rollpitch,
               p.meas_noise_gyro_yaw)
        if key != self._noise_key:
            self._noise_key = key
            with np.errstate(all="ignore"):  # any float a parameter takes, as the C
                self._noise_add = _process_noise(p, dt)
            self._noise_add_list = self._noise_add.tolist()
        jit = kernels()
        if jit is not None:
            jit.process_noise(self.P, self._noise_add)
            self.diag = None
            self._symmetric = True
            return
        if self._symmetric:
            # P is exactly symmetric and bounded since the last clamp: symmetrising it again
            # changes nothing and only the diagonal moves; while it stays within its bounds it
            # is kept as floats and written into P when P is next read.  The double sum of two
            # float32 rounded to float32 is their float32 sum.
            diag = self.diag if self.diag is not None else self._P.diagonal().tolist()
            new = array("f", [a + b for a, b in zip(diag, self._noise_add_list, strict=True)]).tolist()
            total = sum(new)  # NaN makes it unequal to itself
            if total == total and _MIN_F <= min(new) and max(new) <= _MAX_F:
                self.diag = self._pending_diag = new
                return
        P = self.P
        P.flat[::DIM + 1] = P.diagonal() + self._noise_add
        self.P = _bound(_HALF * P + _HALF * P.T)
        self._symmetric = True

    @property
    def P(self) -> np.ndarray:
        """The covariance (9×9 float32, row-major in the state order)."""
        if self._pending_diag is not None:
            self._P.flat[::DIM + 1] = self._pending_diag
            self._pending_diag = None
        return self._P

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self._P = value
        self._pending_diag = None
        self.diag = None

    # -- measurement update --------------------------------------------------------------
    def scalar_update(self, h: np.ndarray, error: np.float32, std_meas_noise: np.float32) -> None:
        """``kalmanCoreScalarUpdate``: one scalar measurement with Jacobian row ``h`` (float32,
        9), innovation ``error`` and measurement noise std dev; the Joseph-form covariance."""
        jit = kernels()
        if jit is not None:
            jit.scalar_update(self.S, self.P, h, F32(error), F32(std_meas_noise))
            self.diag = None
            self._symmetric = True
            self.is_updated = True
            self.version += 1
            return
        P = self.P
        pht = P @ h
        r = std_meas_noise * std_meas_noise
        hphr = r
        for i in np.flatnonzero(h):  # the zero terms of h·PH' add nothing
            hphr = hphr + h[i] * pht[i]
        k = pht / hphr
        self.S += k * F32(error)
        kh = np.outer(k, h) - _EYE
        P = (kh @ P) @ kh.T
        self.P = _bound(_HALF * P + _HALF * P.T + np.outer(k * r, k))
        self._symmetric = True
        self.is_updated = True
        self.version += 1

    def update_with_baro(self, p: KalmanParams, baro_asl: float, flying: bool) -> None:
        """``kalmanCoreUpdateWithBaro`` (not used by the 2026.08 estimator: its baro update is
        compiled out; kept for completeness of the core)."""
        asl = _f(baro_asl)
        if not flying or self.baro_reference_height < 1:
            self.baro_reference_height = asl
        h = np.zeros(DIM, dtype=F32)
        h[Z] = 1
        self.scalar_update(h, (asl - self.baro_reference_height) - self.S[Z],
                           _f(p.meas_noise_baro))

    # -- finalisation and output ---------------------------------------------------------
    def finalize(self) -> bool:
        """``kalmanCoreFinalize``: fold the attitude error into ``q`` (when it is above
        0.1 mrad and below 10 rad) and rotate the covariance with it, rebuild ``R``, zero the
        error, symmetrise and bound ``P``.  False (and nothing done) without an update."""
        if not self.is_updated:
            return False
        jit = kernels()
        if jit is not None:
            jit.finalize(self.S, self.q, self.R, self.P)
            self.diag = None
            self._symmetric = True
            self.is_updated = False
            self.version += 1
            return True
        S = self.S
        v0, v1, v2 = S[D0], S[D1], S[D2]
        lim, big = F32(0.1e-3), F32(10)
        a0, a1, a2 = abs(v0), abs(v1), abs(v2)
        if (a0 > lim or a1 > lim or a2 > lim) and (a0 < big and a1 < big and a2 < big):
            _store_normalised(self.q, _rotate_quat(self.q, v0, v1, v2))
            two = F32(2.0)
            A = np.eye(DIM, dtype=F32)
            A[6:9, 6:9] = _attitude_rotation(v0 / two, v1 / two, v2 / two)
            self.P = (A @ self.P) @ A.T
        self._update_rotation()
        S[D0] = S[D1] = S[D2] = 0
        P = self.P
        self.P = _bound(_HALF * P + _HALF * P.T)
        self._symmetric = True
        self.is_updated = False
        self.version += 1
        return True

    def _update_rotation(self) -> None:
        q0, q1, q2, q3 = self.q[0], self.q[1], self.q[2], self.q[3]
        two = F32(2)
        R = self.R
        R[0, 0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
        R[0, 1] = two * q1 * q2 - two * q0 * q3
        R[0, 2] = two * q1 * q3 + two * q0 * q2
        R[1, 0] = two * q1 * q2 + two * q0 * q3
        R[1, 1] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
        R[1, 2] = two * q2 * q3 - two * q0 * q1
        R[2, 0] = two * q1 * q3 - two * q0 * q2
        R[2, 1] = two * q2 * q3 + two * q0 * q1
        R[2, 2] = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3

    def externalize(self, acc_g: tuple[float, float, float]) -> tuple[list[float], list[float],
                                                                      list[float], list[float]]:
        """``kalmanCoreExternalizeState``: position m, world velocity m/s, world acceleration
        in g without gravity (from the latest body ``acc_g``), quaternion (x, y, z, w).  In
        double from the float32 state: the controller's input, not held to the last bit."""
        S = self.S.tolist()
        R = self.R.tolist()
        px, py, pz = S[PX], S[PY], S[PZ]
        ax, ay, az = acc_g
        vel = [R[i][0] * px + R[i][1] * py + R[i][2] * pz for i in range(3)]
        acc = [R[i][0] * ax + R[i][1] * ay + R[i][2] * az for i in range(3)]
        acc[2] -= 1.0
        q0, q1, q2, q3 = self.q.tolist()
        return [S[X], S[Y], S[Z]], vel, acc, [q1, q2, q3, q0]

    def decouple_xy(self) -> None:
        """``kalmanCoreDecoupleXY``: x, y and their velocities reset to 0 with the maximum
        variance and no correlation (``KALMAN_DECOUPLE_XY`` builds)."""
        self.version += 1
        P = self.P
        for s in (X, PX, Y, PY):
            P[s, :] = 0
            P[:, s] = 0
            P[s, s] = MAX_COVARIANCE
            self.S[s] = 0
        self.diag = None


def within_bounds(core: KalmanCore, max_position: float = 100.0, max_velocity: float = 10.0) -> bool:
    """``kalmanSupervisorIsStateWithinBounds``: every position within ±``max_position`` m and
    body velocity within ±``max_velocity`` m/s (a bound of 0 or less is not checked)."""
    s = core.S.tolist()
    for i in range(3):
        if max_position > 0 and abs(s[X + i]) > max_position:
            return False
        if max_velocity > 0 and abs(s[PX + i]) > max_velocity:
            return False
    return True


class SubSampler:
    """``axis3fSubSampler``: the mean of the samples since the last :meth:`finalize`, times
    ``factor`` (the unit conversion: g → m/s², deg/s → rad/s), float32; the last mean is
    kept when no sample came."""

    def __init__(self, factor: float) -> None:
        self.factor = F32(factor)
        self.samples: list[tuple[float, float, float]] = []
        self.sub = (F32(0.0), F32(0.0), F32(0.0))

    def add(self, x: float, y: float, z: float) -> None:
        self.samples.append((x, y, z))

    @property
    def count(self) -> int:
        return len(self.samples)

    def finalize(self) -> tuple[np.float32, np.float32, np.float32]:
        if self.samples:
            # each sample a float32 (Axis3f), summed in float32 in arrival order (cumsum is
            # sequential, where sum would pair)
            s = np.cumsum(np.array(self.samples, dtype=F32), axis=0, dtype=F32)[-1]
            n = F32(len(self.samples))
            f = self.factor
            self.sub = (s[0] * f / n, s[1] * f / n, s[2] * f / n)
            self.samples = []
        return self.sub
