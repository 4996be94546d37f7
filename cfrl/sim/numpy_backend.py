"""A batched rigid-body integrator in numpy: N drones stepped at once.

Semi-implicit Euler as Bullet integrates (velocities from forces, then positions from the new
velocities; the attitude turned by the exponential map of the new rate), so it agrees with
the pybullet backend to millimetres over a flight.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cfrl.control.power import pwm_to_rpm
from cfrl.geometry import rotation_matrices, yaw_from_quat
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.sim import fused
from cfrl.sim.aero import AeroOptions, body_torques, drag_body, motor_step, rotor_thrusts
from cfrl.sim.model_batch import ModelBatch, column, models_for
from cfrl.sim.state import DroneState


def quat_integrate(quat: np.ndarray, omega_world: np.ndarray, dt: float) -> np.ndarray:
    """Quaternions (x, y, z, w) turned by world-frame rates ``omega_world`` for ``dt``."""
    wx, wy, wz = omega_world[:, 0], omega_world[:, 1], omega_world[:, 2]
    # |ω| summed as np.linalg.norm sums (x² + y²) + z², without its generic dispatch
    angle = np.sqrt(wx * wx + wy * wy + wz * wz) * dt
    half = 0.5 * angle
    # sin(half)/|ω| with its limit dt/2 for small rates
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(angle > 1e-12, np.sin(half) / (angle / dt), 0.5 * dt)
    dx, dy, dz = (omega_world * k[:, None]).T
    dw = np.cos(half)
    x, y, z, w = quat.T
    out = np.empty_like(quat)
    out[:, 0] = dw * x + dx * w + dy * z - dz * y
    out[:, 1] = dw * y - dx * z + dy * w + dz * x
    out[:, 2] = dw * z + dx * y - dy * x + dz * w
    out[:, 3] = dw * w - dx * x - dy * y - dz * z
    ox, oy, oz, ow = out.T
    norm = np.sqrt(((ox * ox + oy * oy) + oz * oz) + ow * ow)
    return out / norm[:, None]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (N, 3) arrays, the products np.cross takes in its order."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


class NumpyPhysics:
    """N drones over a flat floor at z = 0, no collisions between them.

    ``model`` is one airframe for all drones or a sequence of one per drone (per-drone mass,
    inertia, thrust map, motor lag, drag: :class:`~cfrl.sim.model_batch.ModelBatch`).
    ``model`` as an attribute is the first drone's; ``params`` what the integrator reads.
    With numba (:mod:`cfrl.sim.fused`) a step is one compiled loop over the drones, the same
    arithmetic as the numpy code below (``fused=False`` runs that).
    """

    def __init__(self, n: int = 1, dt: float = 0.002, model: CF2X | Sequence[CF2X] = DEFAULT_MODEL,
                 aero: AeroOptions | None = None, fused: bool | None = None) -> None:
        self.n = n
        self.dt = dt
        self.params: CF2X | ModelBatch = models_for(model, n)
        self.model: CF2X = self.params.models[0] if isinstance(self.params, ModelBatch) else self.params
        self.aero = aero or AeroOptions()
        self.time = 0.0
        self.external_force = np.zeros((n, 3))
        self._inertia = np.array(self.params.inertia)
        self._weight = column(self.params.mass) * GRAVITY
        self._s = DroneState.at_rest(n)
        self.fused = _fused_default() if fused is None else bool(fused) and _fused_default()
        self._mp: np.ndarray | None = None
        self._mp_of: object = None

    def reset(self, state: DroneState) -> None:
        self._s = state.copy()
        self.time = 0.0

    def state(self) -> DroneState:
        return self._s

    def truth(self) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
        """Drone 0's state as plain lists (see :meth:`DroneState.first`)."""
        return self._s.first()

    def close(self) -> None:
        pass

    def step(self, pwm: np.ndarray) -> None:
        if self.fused:
            self._step_fused(pwm)
            return
        m, dt, s = self.params, self.dt, self._s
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
        force[:, 2] -= self._weight
        s.vel = s.vel + force * (dt / m.mass)
        s.pos = s.pos + s.vel * dt
        inertia = self._inertia
        gyro = _cross(s.omega, s.omega * inertia)
        s.omega = s.omega + (tau - gyro) / inertia * dt
        s.quat = quat_integrate(s.quat, np.einsum("nij,nj->ni", rot, s.omega), dt)
        self._ground_contact()
        self.time += dt

    def _step_fused(self, pwm: np.ndarray) -> None:
        if self._mp_of is not self.params:  # the model constants as one (N, 15) array
            self._mp, self._mp_of = fused.model_array(self.params, self.n), self.params
        s, n = self._s, self.n
        # new arrays, as the numpy step makes: a state taken before the step stays as it was
        out = DroneState(np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)),
                         np.empty((n, 4)))
        ext = self.external_force
        if not (isinstance(ext, np.ndarray) and ext.shape == (n, 3) and ext.dtype == np.float64
                and ext.flags.c_contiguous):
            ext = np.ascontiguousarray(np.broadcast_to(np.asarray(ext, dtype=float), (n, 3)))
        if not (isinstance(pwm, np.ndarray) and pwm.dtype == np.float64 and pwm.flags.c_contiguous):
            pwm = np.ascontiguousarray(pwm, dtype=float)
        fused.physics_step(self.dt, pwm, self._mp, self.aero.ground_effect, self.aero.drag, ext,
                           _c(s.pos), _c(s.vel), _c(s.quat), _c(s.omega), _c(s.rpm), fused.ROTOR_X,
                           fused.ROTOR_Y, fused.YAW_SIGN, GRAVITY, out.pos, out.vel, out.quat,
                           out.omega, out.rpm)
        self._s = out
        self.time += self.dt

    def _ground_contact(self) -> None:
        s, h = self._s, column(self.params.collision_half_height)
        hit = s.pos[:, 2] < h
        if not hit.any():
            return
        if isinstance(h, np.ndarray):
            h = h[hit]
        # Resting on the floor: stopped, level, yaw kept (a crude contact model that is
        # good enough for take-off and landing; flight tests never touch the floor).
        s.pos[hit, 2] = h
        s.vel[hit] = 0.0
        s.omega[hit] = 0.0
        x, y, z, w = s.quat[hit].T
        yaw = yaw_from_quat(x, y, z, w, np.arctan2)
        level = np.zeros((int(hit.sum()), 4))
        level[:, 2] = np.sin(yaw / 2)
        level[:, 3] = np.cos(yaw / 2)
        s.quat[hit] = level


def _fused_default() -> bool:
    return fused.AVAILABLE


def _c(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (itself when it is one)."""
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)
