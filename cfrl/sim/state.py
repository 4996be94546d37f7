"""The rigid-body state of N simulated drones (SI units, world frame z up)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrl.model import CF2X, DEFAULT_MODEL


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

    def first(self) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
        """Drone 0 as plain lists: (position m, velocity m/s, quaternion xyzw, body rates
        rad/s, rotor speeds RPM)."""
        return (self.pos[0].tolist(), self.vel[0].tolist(), self.quat[0].tolist(),
                self.omega[0].tolist(), self.rpm[0].tolist())

    def copy(self) -> DroneState:
        return DroneState(self.pos.copy(), self.vel.copy(), self.quat.copy(),
                          self.omega.copy(), self.rpm.copy())

    @property
    def n(self) -> int:
        return self.pos.shape[0]


def hover_state(pos: np.ndarray, model: CF2X = DEFAULT_MODEL, n: int = 1) -> DroneState:
    """Drones in the air at ``pos`` (m), level, rotors at the model's hover speed."""
    s = DroneState.at_rest(n, np.asarray(pos, dtype=float))
    s.rpm[:] = model.hover_rpm
    return s
