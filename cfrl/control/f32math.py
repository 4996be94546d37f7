"""math3d.h's vector, matrix and quaternion helpers in float32, as the firmware computes them.

Each operation rounds to float32 in the C's order of evaluation (``np.float32`` scalars), so
ports of the firmware's SI controllers (:mod:`cfrl.control.lee`,
:mod:`cfrl.control.brescianini`) round as the STM32's FPU does.  Vectors are 3-tuples,
matrices row-major 3-tuples of rows, quaternions (x, y, z, w).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

F = np.float32
ZERO = F(0.0)
ONE = F(1.0)
TWO = F(2.0)
HALF = F(0.5)
DEG2RAD = F(F(3.14159265358979323846) / F(180.0))
"""``radians()`` of math3d.h: ``(M_PI_F / 180.0f) * degrees``."""

Vec = tuple[Any, Any, Any]
Mat = tuple[Vec, Vec, Vec]
"""Row-major 3×3 (``m[i][j]``, row i, column j), float32 entries."""


def zv() -> Vec:
    return (ZERO, ZERO, ZERO)


def vadd(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def vsub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def vscl(s: Any, v: Vec) -> Vec:
    return (s * v[0], s * v[1], s * v[2])


def vmul(a: Vec, b: Vec) -> Vec:
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


def vneg(v: Vec) -> Vec:
    return (-v[0], -v[1], -v[2])


def vdot(a: Vec, b: Vec) -> Any:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def vcross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def vnormalize(v: Vec) -> Vec:
    # vdiv: the reciprocal first, then a product per component
    return vscl(ONE / np.sqrt(vdot(v, v)), v)


def clamp(x: Any, lo: Any, hi: Any) -> Any:
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def mcolumns(a: Vec, b: Vec, c: Vec) -> Mat:
    return ((a[0], b[0], c[0]), (a[1], b[1], c[1]), (a[2], b[2], c[2]))


def mcolumn(m: Mat, j: int) -> Vec:
    return (m[0][j], m[1][j], m[2][j])


def mtranspose(m: Mat) -> Mat:
    return mcolumns(m[0], m[1], m[2])


def mmul(a: Mat, b: Mat) -> Mat:
    return tuple(tuple(a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j]
                       for j in range(3)) for i in range(3))  # type: ignore[return-value]


def mvmul(a: Mat, v: Vec) -> Vec:
    return (a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
            a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
            a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2])


def quat2rotmat(x: Any, y: Any, z: Any, w: Any) -> Mat:
    """Rotation matrix of the quaternion (x, y, z, w), math3d.h's expressions."""
    t = TWO
    return ((ONE - t * y * y - t * z * z, t * x * y - t * z * w, t * x * z + t * y * w),
            (t * x * y + t * z * w, ONE - t * x * x - t * z * z, t * y * z - t * x * w),
            (t * x * z - t * y * w, t * y * z + t * x * w, ONE - t * x * x - t * y * y))


def quat2rpy(x: Any, y: Any, z: Any, w: Any) -> Vec:
    """Roll, pitch, yaw (rad) of the quaternion, math3d.h's (pitch NaN past ±1, as asinf)."""
    s = TWO * (w * y - x * z)
    pitch = np.arcsin(s) if -ONE <= s <= ONE else F(math.nan)
    return (np.arctan2(TWO * (w * x + y * z), ONE - TWO * (x * x + y * y)), pitch,
            np.arctan2(TWO * (w * z + x * y), ONE - TWO * (y * y + z * z)))


def mat2quat(m: Mat) -> tuple[Any, Any, Any, Any]:
    def root(v: Any) -> Any:
        return np.sqrt(max(ZERO, v)) / TWO

    w = root(ONE + m[0][0] + m[1][1] + m[2][2])
    x = root(ONE + m[0][0] - m[1][1] - m[2][2])
    y = root(ONE - m[0][0] + m[1][1] - m[2][2])
    z = root(ONE - m[0][0] - m[1][1] + m[2][2])
    return (F(math.copysign(x, m[2][1] - m[1][2])), F(math.copysign(y, m[0][2] - m[2][0])),
            F(math.copysign(z, m[1][0] - m[0][1])), w)


def rpy2quat(r: Any, p: Any, y: Any) -> tuple[Any, Any, Any, Any]:
    cr, sr = np.cos(r / TWO), np.sin(r / TWO)
    cp, sp = np.cos(p / TWO), np.sin(p / TWO)
    cy, sy = np.cos(y / TWO), np.sin(y / TWO)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def state_yaw_deg(x: Any, y: Any, z: Any, w: Any) -> Any:
    """``state->attitude.yaw``, deg, as the Kalman core computes it from its quaternion."""
    yaw = np.arctan2(TWO * (x * y + w * z), w * w + x * x - y * y - z * z)
    return yaw * F(57.29577951308232)


def yaw_quat(yaw_deg: float) -> tuple[float, float, float, float]:
    """The setpoint quaternion of a full-state setpoint whose yaw is ``yaw_deg`` (the twin's
    decoder keeps the yaw of the quaternion it decodes, the only part the Lee reads)."""
    h = math.radians(yaw_deg) / 2.0
    return (0.0, 0.0, float(F(math.sin(h))), float(F(math.cos(h))))
