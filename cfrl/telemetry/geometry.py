"""Quaternion ↔ Euler conversions for recording and reading states (radians, x-y-z-w order).

Euler angles are ZYX (yaw, then pitch, then roll) of the body-to-world rotation, right-handed:
positive pitch turns the nose down.  The Crazyflie firmware's ``stateEstimate.pitch`` uses the
legacy opposite sign (and degrees).
"""

from __future__ import annotations

import numpy as np


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(…, 4) quaternions (x, y, z, w) to (…, 3) roll, pitch, yaw in rad."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q / np.where(n > 0, n, 1.0), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    # Clip: rounding can push the sine a hair past ±1 at ±90° pitch.
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_from_euler(rpy: np.ndarray) -> np.ndarray:
    """(…, 3) roll, pitch, yaw in rad to (…, 4) unit quaternions (x, y, z, w)."""
    rpy = np.asarray(rpy, dtype=float)
    cr, cp, cy = (np.cos(rpy[..., i] / 2) for i in range(3))
    sr, sp, sy = (np.sin(rpy[..., i] / 2) for i in range(3))
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)
