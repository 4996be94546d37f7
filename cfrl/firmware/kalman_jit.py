"""The Kalman core's matrix work compiled with numba, operation for operation as the C.

:mod:`cfrl.firmware.kalman_core` spends its time in numpy's per-call overhead (a 9×9
product costs microseconds whatever its size); here the prediction, the scalar update, the
finalisation and the process noise are each one compiled call, in float32 throughout and in
the C's order: the matrix products as a plain sequential sum (as CMSIS's reference
``arm_mat_mult_f32`` and the cross-check's harness compute them), the symmetrisation and
bounds element by element.  Every constant is a float32 (numba would widen a Python float
to double); numba keeps IEEE semantics (no fast-math, no contraction into FMA).  Without
numba (or with ``CFRL_NUMBA=0``) the core runs its numpy code, held to the same C.

Arrays: ``S`` (9), ``q`` (4, w x y z), ``R`` (3×3), ``P`` (9×9), all float32 and modified in
place; ``par`` the flying prediction's float32 parameters: drag x y z (1/s), centre of
pressure x y z (m), attitude reversion.
"""

from __future__ import annotations

import math

import numpy as np

from cfrl.control.jit import AVAILABLE, njit

F32 = np.float32
_0, _HALF, _1, _2 = F32(0.0), F32(0.5), F32(1.0), F32(2.0)
_G = F32(9.81)
_MAXC, _MINC, _EPS = F32(100.0), F32(1e-6), F32(1e-6)
_LIM, _BIG = F32(0.1e-3), F32(10.0)
N = 9


@njit(cache=True)
def _mult(a, b, c):  # c = a @ b, sequential float32 sums
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            s = _0
            for k in range(a.shape[1]):
                s += a[i, k] * b[k, j]
            c[i, j] = s


@njit(cache=True)
def _sym_bound(P, v):  # P ← ½P + ½Pᵀ (+ v_i v_j' terms from ``v``), then the bounds
    for i in range(N):
        for j in range(i, N):
            p = _HALF * P[i, j] + _HALF * P[j, i] + v[i, j]
            if math.isnan(p) or p > _MAXC:
                P[i, j] = P[j, i] = _MAXC
            elif i == j and p < _MINC:
                P[i, j] = P[j, i] = _MINC
            else:
                P[i, j] = P[j, i] = p


@njit(cache=True)
def _rotate_cov(A, P):  # P ← A P Aᵀ
    t1 = np.empty((N, N), dtype=np.float32)
    t2 = np.empty((N, N), dtype=np.float32)
    _mult(A, P, t1)
    for i in range(N):
        for j in range(N):
            t2[i, j] = A[j, i]
    _mult(t1, t2, P)


@njit(cache=True)
def _att_block(A, d0, d1, d2):
    A[6, 6] = _1 - d1 * d1 / _2 - d2 * d2 / _2
    A[6, 7] = d2 + d0 * d1 / _2
    A[6, 8] = -d1 + d0 * d2 / _2
    A[7, 6] = -d2 + d0 * d1 / _2
    A[7, 7] = _1 - d0 * d0 / _2 - d2 * d2 / _2
    A[7, 8] = d0 + d1 * d2 / _2
    A[8, 6] = d1 + d0 * d2 / _2
    A[8, 7] = -d0 + d1 * d2 / _2
    A[8, 8] = _1 - d0 * d0 / _2 - d1 * d1 / _2


@njit(cache=True)
def _rotate_q(q, v0, v1, v2, t):  # t ← dq(v) ⊗ q, not normalised
    angle = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2) + _EPS
    ca = math.cos(angle / _2)
    sa = math.sin(angle / _2)
    a, b, c, d = ca, sa * v0 / angle, sa * v1 / angle, sa * v2 / angle
    t[0] = a * q[0] - b * q[1] - c * q[2] - d * q[3]
    t[1] = b * q[0] + a * q[1] + d * q[2] - c * q[3]
    t[2] = c * q[0] - d * q[1] + a * q[2] + b * q[3]
    t[3] = d * q[0] + c * q[1] - b * q[2] + a * q[3]


@njit(cache=True)
def _normalise(q, t):
    norm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2] + t[3] * t[3]) + _EPS
    for i in range(4):
        q[i] = t[i] / norm


@njit(cache=True)
def predict(S, q, R, P, iq, par, acc, gyro, dt, flying):
    """``predictDt``: the covariance through the linearised dynamics, then the state."""
    A = np.zeros((N, N), dtype=np.float32)
    for i in range(N):
        A[i, i] = _1
    for i in range(3):
        for j in range(3):
            A[i, 3 + j] = R[i, j] * dt
    px, py, pz = S[3], S[4], S[5]
    for i in range(3):
        A[i, 6] = (py * R[i, 2] - pz * R[i, 1]) * dt
        A[i, 7] = (-px * R[i, 2] + pz * R[i, 0]) * dt
        A[i, 8] = (px * R[i, 1] - py * R[i, 0]) * dt
    gx, gy, gz = gyro[0], gyro[1], gyro[2]
    if flying:
        A[3, 3] = _1 - dt * par[0]
        A[4, 4] = _1 - dt * par[1]
        A[5, 5] = _1 - dt * par[2]
    A[4, 3] = -gz * dt
    A[5, 3] = gy * dt
    A[3, 4] = gz * dt
    A[5, 4] = -gx * dt
    A[3, 5] = -gy * dt
    A[4, 5] = gx * dt
    A[4, 6] = -_G * R[2, 2] * dt
    A[5, 6] = _G * R[2, 1] * dt
    A[3, 7] = _G * R[2, 2] * dt
    A[5, 7] = -_G * R[2, 0] * dt
    A[3, 8] = -_G * R[2, 1] * dt
    A[4, 8] = _G * R[2, 0] * dt
    _att_block(A, gx * dt / _2, gy * dt / _2, gz * dt / _2)
    _rotate_cov(A, P)

    dt2 = dt * dt
    ax, ay, az = acc[0], acc[1], acc[2]
    if flying:
        dx = px * dt
        dy = py * dt
        dz = pz * dt + az * dt2 / _2
    else:
        dx = px * dt + ax * dt2 / _2
        dy = py * dt + ay * dt2 / _2
        dz = pz * dt + az * dt2 / _2
    S[0] = S[0] + (R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz)
    S[1] = S[1] + (R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz)
    S[2] = S[2] + (R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz - _G * dt2 / _2)
    if flying:
        vcx = px + gy * par[5] - gz * par[4]
        vcy = py + gz * par[3] - gx * par[5]
        vcz = pz + gx * par[4] - gy * par[3]
        S[3] = S[3] + dt * (gz * py - gy * pz - _G * R[2, 0] - par[0] * vcx)
        S[4] = S[4] + dt * (-gz * px + gx * pz - _G * R[2, 1] - par[1] * vcy)
        S[5] = S[5] + dt * (az + gy * px - gx * py - _G * R[2, 2] - par[2] * vcz)
    else:
        S[3] = S[3] + dt * (ax + gz * py - gy * pz - _G * R[2, 0])
        S[4] = S[4] + dt * (ay - gz * px + gx * pz - _G * R[2, 1])
        S[5] = S[5] + dt * (az + gy * px - gx * py - _G * R[2, 2])
    t = np.empty(4, dtype=np.float32)
    _rotate_q(q, dt * gx, dt * gy, dt * gz, t)
    if not flying:
        rev = par[6]
        keep = _1 - rev
        for i in range(4):
            t[i] = keep * t[i] + rev * iq[i]
    _normalise(q, t)


@njit(cache=True)
def process_noise(P, add):
    """``addProcessNoiseDt`` given its diagonal additions ``add``."""
    for i in range(N):
        P[i, i] += add[i]
    _sym_bound(P, np.zeros((N, N), dtype=np.float32))


@njit(cache=True)
def scalar_update(S, P, h, error, std):
    """``kalmanCoreScalarUpdate``: the gain, the state, the Joseph-form covariance."""
    pht = np.empty(N, dtype=np.float32)
    for i in range(N):
        s = _0
        for k in range(N):
            s += P[i, k] * h[k]
        pht[i] = s
    r = std * std
    hphr = r
    for i in range(N):
        hphr += h[i] * pht[i]
    k = np.empty(N, dtype=np.float32)
    for i in range(N):
        k[i] = pht[i] / hphr
        S[i] = S[i] + k[i] * error
    t1 = np.empty((N, N), dtype=np.float32)
    for i in range(N):
        for j in range(N):
            t1[i, j] = _0 + k[i] * h[j]
        t1[i, i] -= _1
    t2 = np.empty((N, N), dtype=np.float32)
    for i in range(N):
        for j in range(N):
            t2[i, j] = t1[j, i]
    t3 = np.empty((N, N), dtype=np.float32)
    _mult(t1, P, t3)
    _mult(t3, t2, P)
    v = np.empty((N, N), dtype=np.float32)
    for i in range(N):
        for j in range(N):
            v[i, j] = k[i] * r * k[j]
    _sym_bound(P, v)


@njit(cache=True)
def finalize(S, q, R, P):
    """``kalmanCoreFinalize`` (after an update): the attitude error into ``q`` and ``P``,
    ``R`` from ``q``, the error zeroed, ``P`` symmetrised and bounded."""
    v0, v1, v2 = S[6], S[7], S[8]
    a0, a1, a2 = abs(v0), abs(v1), abs(v2)
    if (a0 > _LIM or a1 > _LIM or a2 > _LIM) and (a0 < _BIG and a1 < _BIG and a2 < _BIG):
        t = np.empty(4, dtype=np.float32)
        _rotate_q(q, v0, v1, v2, t)
        _normalise(q, t)
        A = np.zeros((N, N), dtype=np.float32)
        for i in range(6):
            A[i, i] = _1
        _att_block(A, v0 / _2, v1 / _2, v2 / _2)
        _rotate_cov(A, P)
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    R[0, 0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    R[0, 1] = _2 * q1 * q2 - _2 * q0 * q3
    R[0, 2] = _2 * q1 * q3 + _2 * q0 * q2
    R[1, 0] = _2 * q1 * q2 + _2 * q0 * q3
    R[1, 1] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    R[1, 2] = _2 * q2 * q3 - _2 * q0 * q1
    R[2, 0] = _2 * q1 * q3 - _2 * q0 * q2
    R[2, 1] = _2 * q2 * q3 + _2 * q0 * q1
    R[2, 2] = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    S[6] = S[7] = S[8] = _0
    _sym_bound(P, np.zeros((N, N), dtype=np.float32))


_warm = False


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel now, once per process: the first
    call costs one to two seconds, which inside the real-time loop would stall the drone."""
    global _warm
    if _warm or not AVAILABLE:
        return
    S, q, R = np.zeros(N, dtype=F32), np.array((1, 0, 0, 0), dtype=F32), np.eye(3, dtype=F32)
    P = np.eye(N, dtype=F32)
    v3 = np.zeros(3, dtype=F32)
    predict(S, q, R, P, q.copy(), np.zeros(7, dtype=F32), v3, v3, F32(0.01), False)
    process_noise(P, np.zeros(N, dtype=F32))
    h = np.zeros(N, dtype=F32)
    h[0] = 1
    scalar_update(S, P, h, F32(0.0), F32(1.0))
    finalize(S, q, R, P)
    _warm = True


__all__ = ["AVAILABLE", "finalize", "predict", "process_noise", "scalar_update", "warm_up"]
