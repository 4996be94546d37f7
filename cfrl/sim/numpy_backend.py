"""A batched rigid-body integrator in numpy: N drones stepped at once.

Semi-implicit Euler as Bullet integrates (velocities from forces, then positions from the new
velocities; the attitude turned by the exponential map of the new rate), so it agrees with
the pybullet backend to millimetres over a flight.
"""

from __future__ import annotations

import numpy as np

from cfrl.control.power import pwm_to_rpm
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.sim.aero import AeroOptions, body_torques, drag_body, motor_step, rotor_thrusts
from cfrl.sim.state import DroneState, rotation_matrices


def quat_integrate(quat: np.ndarray, omega_world: np.ndarray, dt: float) -> np.ndarray:
    """Quaternions (x, y, z, w) turned by world-frame rates ``omega_world`` for ``dt``."""
    angle = np.linalg.norm(omega_world, axis=1) * dt
    half = 0.5 * angle
    # sin(half)/|ω| with its limit dt/2 for small rates
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(angle > 1e-12, np.sin(half) / (angle / dt), 0.5 * dt)
    dx, dy, dz = (omega_world * k[:, None]).T
    dw = np.cos(half)
    x, y, z, w = quat.T
    out = np.stack([
        dw * x + dx * w + dy * z - dz * y,
        dw * y - dx * z + dy * w + dz * x,
        dw * z + dx * y - dy * x + dz * w,
        dw * w - dx * x - dy * y - dz * z,
    ], axis=-1)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


class NumpyPhysics:
    """N drones over a flat floor at z = 0, no collisions between them."""

    def __init__(self, n: int = 1, dt: float = 0.002, model: CF2X = DEFAULT_MODEL,
                 aero: AeroOptions | None = None) -> None:
        self.n = n
        self.dt = dt
        self.model = model
        self.aero = aero or AeroOptions()
        self.time = 0.0
        self.external_force = np.zeros((n, 3))
        self._inertia = np.array(model.inertia)
        self._s = DroneState.at_rest(n)

    def reset(self, state: DroneState) -> None:
        self._s = state.copy()
        self.time = 0.0

    def state(self) -> DroneState:
        return self._s

    def close(self) -> None:
        pass

    def step(self, pwm: np.ndarray) -> None:
        m, dt, s = self.model, self.dt, self._s
        s.rpm = motor_step(s.rpm, pwm_to_rpm(pwm, m), m, dt)
        rot = rotation_matrices(s.quat)
        f = rotor_thrusts(s.rpm, s.pos, rot, m, self.aero)
        tau = body_torques(f, s.rpm, m)
        force_body = np.zeros((self.n, 3))
        force_body[:, 2] = f.sum(axis=1)
        if self.aero.drag:
            vel_body = np.einsum("nji,nj->ni", rot, s.vel)
            force_body += drag_body(vel_body, s.rpm, m)
        force = np.einsum("nij,nj->ni", rot, force_body) + self.external_force
        force[:, 2] -= m.mass * GRAVITY
        s.vel = s.vel + force * (dt / m.mass)
        s.pos = s.pos + s.vel * dt
        inertia = self._inertia
        gyro = np.cross(s.omega, s.omega * inertia)
        s.omega = s.omega + (tau - gyro) / inertia * dt
        s.quat = quat_integrate(s.quat, np.einsum("nij,nj->ni", rot, s.omega), dt)
        self._ground_contact()
        self.time += dt

    def _ground_contact(self) -> None:
        s, h = self._s, self.model.collision_half_height
        hit = s.pos[:, 2] < h
        if not hit.any():
            return
        # Resting on the floor: stopped, level, yaw kept (a crude contact model that is
        # good enough for take-off and landing; flight tests never touch the floor).
        s.pos[hit, 2] = h
        s.vel[hit] = 0.0
        s.omega[hit] = 0.0
        x, y, z, w = s.quat[hit].T
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        level = np.zeros((int(hit.sum()), 4))
        level[:, 2] = np.sin(yaw / 2)
        level[:, 3] = np.cos(yaw / 2)
        s.quat[hit] = level
