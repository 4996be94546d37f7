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

from cfrl.control.power import pwm_to_rpm
from cfrl.errors import ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.sim.aero import ROTOR_XY, AeroOptions, body_torques, drag_body, motor_step, rotor_thrusts
from cfrl.sim.state import DroneState, rotation_matrices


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

    def reset(self, state: DroneState) -> None:
        c = self._cid
        pb.resetBasePositionAndOrientation(self._body, state.pos[0].tolist(),
                                           state.quat[0].tolist(), physicsClientId=c)
        rot = rotation_matrices(state.quat)[0]
        pb.resetBaseVelocity(self._body, state.vel[0].tolist(), (rot @ state.omega[0]).tolist(),
                             physicsClientId=c)
        self._rpm = state.rpm.copy()
        self.time = 0.0

    def state(self) -> DroneState:
        c = self._cid
        pos, quat = pb.getBasePositionAndOrientation(self._body, physicsClientId=c)
        vel, omega_w = pb.getBaseVelocity(self._body, physicsClientId=c)
        q = np.array([quat])
        rot = rotation_matrices(q)[0]
        return DroneState(pos=np.array([pos]), vel=np.array([vel]), quat=q,
                          omega=(rot.T @ np.array(omega_w))[None, :], rpm=self._rpm.copy())

    def step(self, pwm: np.ndarray) -> None:
        c, b, m = self._cid, self._body, self.model
        self._rpm = motor_step(self._rpm, pwm_to_rpm(pwm, m), m, self.dt)
        needs_state = self.aero.ground_effect or self.aero.drag
        if needs_state:
            st = self.state()
            rot = rotation_matrices(st.quat)
            f = rotor_thrusts(self._rpm, st.pos, rot, m, self.aero)
        else:
            rot = None
            f = m.kf * self._rpm * self._rpm
        for i in range(4):
            pb.applyExternalForce(b, -1, [0.0, 0.0, float(f[0, i])], self._rotor_pos[i],
                                  pb.LINK_FRAME, physicsClientId=c)
        tau_z = float(body_torques(f, self._rpm, m)[0, 2])
        if rot is None:
            _, quat = pb.getBasePositionAndOrientation(b, physicsClientId=c)
            rot = rotation_matrices(np.array([quat]))
        # Torques are given in the world frame: pybullet's LINK_FRAME torque on a base is
        # not reliable across versions.
        pb.applyExternalTorque(b, -1, (rot[0][:, 2] * tau_z).tolist(), pb.WORLD_FRAME,
                               physicsClientId=c)
        if self.aero.drag:
            vel_body = rot[0].T @ st.vel[0]
            d = drag_body(vel_body[None, :], self._rpm, m)[0]
            pb.applyExternalForce(b, -1, d.tolist(), [0.0, 0.0, 0.0], pb.LINK_FRAME,
                                  physicsClientId=c)
        if np.any(self.external_force):
            pos, _ = pb.getBasePositionAndOrientation(b, physicsClientId=c)
            pb.applyExternalForce(b, -1, self.external_force[0].tolist(), pos, pb.WORLD_FRAME,
                                  physicsClientId=c)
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
