"""The reference physics: one CF2X in a pybullet world (headless unless ``gui``).

Each rotor's thrust is applied at its arm in the body frame and the yaw reaction torque about
the centre of mass, so pybullet (not our code) integrates the rigid body, the floor contact
and the attitude.  Rotor forces come from :mod:`cfrl.sim.aero`, shared with the numpy
backend.
"""

from __future__ import annotations

import os

import numpy as np

from cfrl.sim._quiet import quiet_stderr

with quiet_stderr():  # pybullet prints a build-time banner on import
    import pybullet as pb

from cfrl.control.power import PWM_MAX, pwm_to_rpm
from cfrl.errors import ConfigError
from cfrl.geometry import rotation_matrices
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.sim.aero import ROTOR_XY, YAW_SIGN, AeroOptions, drag_body, motor_step, rotor_thrusts
from cfrl.sim.state import DroneState


class PybulletPhysics:
    """One drone; ``n`` is always 1 so it fits the batched interface."""

    n = 1

    def __init__(self, dt: float = 0.002, model: CF2X = DEFAULT_MODEL,
                 aero: AeroOptions | None = None, gui: bool = False) -> None:
        if gui and not os.environ.get("DISPLAY"):
            raise ConfigError("--gui needs a display (DISPLAY is not set)")
        self.dt = dt
        self.model = model
        self.aero = aero or AeroOptions()
        self.time = 0.0
        self.external_force = np.zeros((1, 3))
        with quiet_stderr():
            self._cid = pb.connect(pb.GUI if gui else pb.DIRECT)
        pb.setGravity(0, 0, -GRAVITY, physicsClientId=self._cid)
        pb.setTimeStep(dt, physicsClientId=self._cid)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=self._cid)
        pb.createMultiBody(0, plane, physicsClientId=self._cid)
        h = model.collision_half_height
        half = [model.arm * 0.75, model.arm * 0.75, h]
        box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=self._cid)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.2, 0.2, 0.2, 1],
                                   physicsClientId=self._cid)
        self._body = pb.createMultiBody(model.mass, box, vis, basePosition=[0, 0, h],
                                        physicsClientId=self._cid)
        pb.changeDynamics(self._body, -1, localInertiaDiagonal=list(model.inertia),
                          linearDamping=0.0, angularDamping=0.0,
                          activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                          physicsClientId=self._cid)
        arm = ROTOR_XY * model.arm
        self._rotor_pos = [[float(x), float(y), 0.0] for x, y in arm]
        self._rpm = np.zeros((1, 4))
        self._yaw_sign = [float(x) for x in YAW_SIGN]

    def reset(self, state: DroneState) -> None:
        c = self._cid
        pb.resetBasePositionAndOrientation(self._body, state.pos[0].tolist(),
                                           state.quat[0].tolist(), physicsClientId=c)
        rot = rotation_matrices(state.quat)[0]
        pb.resetBaseVelocity(self._body, state.vel[0].tolist(), (rot @ state.omega[0]).tolist(),
                             physicsClientId=c)
        self._rpm = state.rpm.copy()
        self.time = 0.0

    def _rot(self, quat: tuple) -> tuple:
        """Row-major body-to-world rotation (9 floats) from pybullet's quaternion."""
        return pb.getMatrixFromQuaternion(quat, physicsClientId=self._cid)

    def state(self) -> DroneState:
        c = self._cid
        pos, quat = pb.getBasePositionAndOrientation(self._body, physicsClientId=c)
        vel, w = pb.getBaseVelocity(self._body, physicsClientId=c)
        r = self._rot(quat)
        # body rates = Rᵀ ω_world
        omega = [r[0] * w[0] + r[3] * w[1] + r[6] * w[2],
                 r[1] * w[0] + r[4] * w[1] + r[7] * w[2],
                 r[2] * w[0] + r[5] * w[1] + r[8] * w[2]]
        return DroneState(pos=np.array([pos]), vel=np.array([vel]), quat=np.array([quat]),
                          omega=np.array([omega]), rpm=self._rpm.copy())

    def truth(self) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
        """:meth:`state` as plain lists: (position m, velocity m/s, quaternion xyzw, body
        rates rad/s, rotor speeds RPM), without building arrays (the simulated firmware reads
        it every physics step)."""
        c = self._cid
        pos, quat = pb.getBasePositionAndOrientation(self._body, physicsClientId=c)
        vel, w = pb.getBaseVelocity(self._body, physicsClientId=c)
        r = self._rot(quat)
        omega = [r[0] * w[0] + r[3] * w[1] + r[6] * w[2],
                 r[1] * w[0] + r[4] * w[1] + r[7] * w[2],
                 r[2] * w[0] + r[5] * w[1] + r[8] * w[2]]
        return list(pos), list(vel), list(quat), omega, self._rpm[0].tolist()

    def _rotor_speeds(self, pwm: np.ndarray) -> list[float]:
        """The rotor speeds (RPM) after this step for PWM (1, 4): :func:`pwm_to_rpm` and
        :func:`motor_step` on plain floats, the same doubles."""
        m = self.model
        row = pwm[0].tolist() if isinstance(pwm, np.ndarray) else [float(x) for x in pwm[0]]
        cmd = [m.pwm2rpm_scale * min(x, float(PWM_MAX)) + m.pwm2rpm_const if x > 0.0 else 0.0 for x in row]
        tau = m.motor_tau
        if tau <= 0.0:
            return cmd
        alpha = min(1.0, self.dt / tau)
        return [r + alpha * (x - r) for r, x in zip(self._rpm[0].tolist(), cmd, strict=True)]

    def step(self, pwm: np.ndarray) -> None:
        c, b, m = self._cid, self._body, self.model
        pos, quat = pb.getBasePositionAndOrientation(b, physicsClientId=c)
        if self.aero.ground_effect or self.aero.drag or isinstance(m.motor_tau, np.ndarray):
            self._rpm = motor_step(self._rpm, pwm_to_rpm(pwm, m), m, self.dt)
            rot = rotation_matrices(np.array([quat]))
            f = rotor_thrusts(self._rpm, np.array([pos]), rot, m, self.aero)[0].tolist()
            rpm = self._rpm[0].tolist()
        else:
            rpm = self._rotor_speeds(pwm)
            self._rpm = np.array([rpm])
            f = [m.kf * x * x for x in rpm]
        for i in range(4):
            pb.applyExternalForce(b, -1, [0.0, 0.0, f[i]], self._rotor_pos[i], pb.LINK_FRAME,
                                  physicsClientId=c)
        rpm2 = [x * x for x in rpm]
        tau_z = m.km * float(sum(s * r for s, r in zip(self._yaw_sign, rpm2, strict=True)))
        r = self._rot(quat)
        # Torques are given in the world frame: pybullet's LINK_FRAME torque on a base is
        # not reliable across versions.
        pb.applyExternalTorque(b, -1, [r[2] * tau_z, r[5] * tau_z, r[8] * tau_z], pb.WORLD_FRAME,
                               physicsClientId=c)
        if self.aero.drag:
            vel, _ = pb.getBaseVelocity(b, physicsClientId=c)
            rm = np.array(r).reshape(3, 3)
            d = drag_body((rm.T @ np.array(vel))[None, :], self._rpm, m)[0]
            pb.applyExternalForce(b, -1, d.tolist(), [0.0, 0.0, 0.0], pb.LINK_FRAME,
                                  physicsClientId=c)
        ext = self.external_force[0].tolist()
        if ext[0] or ext[1] or ext[2]:
            pb.applyExternalForce(b, -1, ext, pos, pb.WORLD_FRAME, physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)
        self.time += self.dt

    def close(self) -> None:
        if self._cid is not None and pb.isConnected(self._cid):
            pb.disconnect(self._cid)
        self._cid = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
