"""The rigid-body state of N simulated drones (SI units, world frame z up)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class DroneState:
    """Arrays with the drone index first.

    pos (N, 3) m; vel (N, 3) m/s world frame; quat (N, 4) x, y, z, w body to world;
    omega (N, 3) body rates rad/s (x forward, y left, z up); rpm (N, 4) rotor speeds.
    """

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    omega: np.ndarray
    rpm: np.ndarray

    @classmethod
    def at_rest(cls, n: int, pos: np.ndarray | None = None) -> DroneState:
        p = np.zeros((n, 3)) if pos is None else np.array(np.broadcast_to(pos, (n, 3)), float)
        q = np.zeros((n, 4))
        q[:, 3] = 1.0
        return cls(pos=p, vel=np.zeros((n, 3)), quat=q, omega=np.zeros((n, 3)),
                   rpm=np.zeros((n, 4)))

    def copy(self) -> DroneState:
        return DroneState(self.pos.copy(), self.vel.copy(), self.quat.copy(),
                          self.omega.copy(), self.rpm.copy())

    @property
    def n(self) -> int:
        return self.pos.shape[0]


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


def euler_rpy(quat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad, ZYX convention, standard signs) from quaternions (N, 4)."""
    x, y, z, w = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)
