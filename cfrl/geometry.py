"""Units and attitude conversions: the one place they are written.

Inside cfrl everything is SI and radians; degrees appear only where the firmware speaks them
(setpoint angles, ``gyro.*`` logs, ``stateEstimate.roll/pitch/yaw``).  Quaternions are
x, y, z, w (body to world).  Euler angles are ZYX (yaw, then pitch, then roll), right-handed,
positive pitch nose down; the firmware's *legacy* pitch (``stateEstimate.pitch``,
``state->attitude.pitch``) has the opposite sign.

The functions take numpy arrays of any leading shape (…, 4) / (…, 3).  :func:`yaw_from_quat`
also takes Python floats (with ``math.atan2``) or per-drone arrays (with ``np.arctan2``), so
the controllers' scalar and batched paths share it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

RAD2DEG = 180.0 / math.pi
"""Degrees per radian."""
DEG2RAD = math.pi / 180.0
"""Radians per degree."""


def yaw_from_quat(x: Any, y: Any, z: Any, w: Any, atan2: Callable[[Any, Any], Any] = math.atan2) -> Any:
    """Yaw (rad) of the quaternion (x, y, z, w): the firmware's ``atan2(2(wz + xy), 1 − 2(y² + z²))``."""
    return atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def rpy_from_quat(quat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (…, 3) rad (ZYX, standard signs) from quaternions (…, 4), not normalised."""
    q = np.asarray(quat, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    # clip: rounding can push the sine a hair past ±1 at ±90° pitch
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = yaw_from_quat(x, y, z, w, np.arctan2)
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """Unit quaternions (…, 4) x, y, z, w from roll, pitch, yaw (…, 3) rad, ZYX."""
    rpy = np.asarray(rpy, dtype=float)
    r, p, y = rpy[..., 0] * 0.5, rpy[..., 1] * 0.5, rpy[..., 2] * 0.5
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=-1)


def legacy_rpy_deg(quat: Any) -> tuple[float, float, float]:
    """Roll, pitch (legacy sign, + nose up) and yaw in degrees of one quaternion (x, y, z, w),
    as the Kalman estimator computes ``state->attitude`` (its own closed form, floats)."""
    x, y, z, w = (float(quat[i]) for i in range(4))
    yaw = math.atan2(2.0 * (x * y + w * z), w * w + x * x - y * y - z * z)
    # clamp: a unit quaternion can round to |s| a hair above 1, where asin is undefined
    s = max(-1.0, min(1.0, -2.0 * (x * z - w * y)))
    pitch = math.asin(s)
    roll = math.atan2(2.0 * (y * z + w * x), w * w - x * x - y * y + z * z)
    return roll * RAD2DEG, -pitch * RAD2DEG, yaw * RAD2DEG


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a ⊗ b`` (…, 4) of x, y, z, w quaternions (…, 4): rotate by ``b``,
    then by ``a``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz],
                    axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugates (…, 4) of x, y, z, w quaternions: the inverse rotations of unit ones."""
    return np.asarray(q, dtype=float) * np.array([-1.0, -1.0, -1.0, 1.0])


def rotation_matrices(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3), body to world, from quaternions x, y, z, w (N, 4)."""
    x, y, z, w = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    r = np.empty((quat.shape[0], 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - w * z)
    r[:, 0, 2] = 2 * (x * z + w * y)
    r[:, 1, 0] = 2 * (x * y + w * z)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - w * x)
    r[:, 2, 0] = 2 * (x * z - w * y)
    r[:, 2, 1] = 2 * (y * z + w * x)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r
