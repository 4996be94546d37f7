"""The simulated Crazyflie's body: the airframe under the firmware.

The physics backend (pybullet or numpy) with the drone standing on the floor at its start
position, the named model's identified effects between the motor commands and the rotors
(:func:`cfrl.sim.effects_loop.effects_one`: the firmware's battery compensation, trim, the
thrust curve, drag; with ``motorPowerSet`` the override reaching the motors uncompensated),
the battery (:func:`cfrl.firmware.battery.battery_for`) and the truth the estimator and the
``simTruth`` logs read after each physics step.  A mixin of :class:`cfrl.firmware.firmware.
Firmware`, which calls :meth:`Body._init_body` once and :meth:`Body._step_physics` every
physics step.  SI units: m, m/s, rad/s, RPM, V.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from cfrl.firmware.battery import battery_for
from cfrl.sim.backend import make_physics
from cfrl.sim.effects import Actuator
from cfrl.sim.effects_loop import effects_one
from cfrl.sim.models import load_named
from cfrl.sim.state import DroneState

if TYPE_CHECKING:
    from cfrl.firmware.options import SimOptions
    from cfrl.sim.world import Member


class Body:
    """The airframe part of the simulated firmware (see the module)."""

    # set by the Firmware before _init_body / each physics step
    options: SimOptions
    world_member: Member | None
    now_ms: int
    pwm: list[int]
    params: Any

    def _init_body(self) -> None:
        named = load_named(self.options.model)
        self.model = named.model
        self.physics = make_physics(self.options.backend, n=1, dt=self.options.physics_step,
                                    model=self.model, aero=named.aero)
        # on the floor at the start position: the truth is world-frame; what the estimator
        # makes of it is the deck's business (cfrl.firmware.estimator: lighthouse absolute,
        # flow relative to where it stands)
        sx, sy = self.options.start
        self.physics.reset(DroneState.at_rest(1, np.array([sx, sy, self.model.collision_half_height])))
        self.physics.external_force[:] = np.array(self.options.wind, dtype=float)
        # the model's identified effects (battery, firmware compensation, trim, drag) between
        # the power distribution and the rotors, as the fast path flies them (cfrl.sim.effects)
        self._effects = named.effects if named.effects.any else None
        self._actuator = Actuator([named.effects], self.options.physics_step, [self.model]) \
            if self._effects else None
        # motors.c motorsSetRatio: with motorPowerSet.enable the parameter *replaces* the ratio
        # the power distribution compensated, so the override reaches the motors uncompensated
        self._override_actuator = Actuator([dataclasses.replace(named.effects, compensation=False)],
                                           self.options.physics_step, [self.model]) \
            if self._effects and named.effects.compensation else None
        self._ticks_per_physics = int(round(self.options.physics_step * 1000))
        s = self.physics.state()
        self.truth_pos = s.pos[0].tolist()
        self.truth_vel = s.vel[0].tolist()
        self.truth_quat = s.quat[0].tolist()
        self.truth_omega = s.omega[0].tolist()
        self.truth_rpm = s.rpm[0].tolist()
        if self.world_member is not None:
            self.world_member.place(self.truth_pos, 0)
        self.truth_acc = [0.0, 0.0, 0.0]
        self.battery = battery_for(named.effects, self.options.vbat)

    def _step_physics(self) -> None:
        # plain floats all the way (Actuator.step_one, PybulletPhysics.truth): this runs every
        # 1 ms of wall time, and numpy on four numbers costs more than the arithmetic
        pwm: list[float] = [float(x) for x in self.pwm]
        if self._actuator is not None and self._effects is not None:
            act = self._actuator
            if self._override_actuator is not None and self.params["motorPowerSet.enable"]:
                act = self._override_actuator
            pwm, force = effects_one(act, self._effects, self.model, pwm, float(self.battery.vbat),
                                     self.truth_vel, self.options.wind)
            if self._override_actuator is not None:
                # one battery filter (stabilizer.c runs it every tick, override or not)
                other = self._override_actuator if act is self._actuator else self._actuator
                other.v_filtered = act.v_filtered.copy()
            if force is not None:
                self.physics.external_force[0] = force
        self.physics.step(np.array([pwm]))
        pos, vel, quat, omega, rpm = self.physics.truth()
        dt = self.options.physics_step
        self.truth_acc = [(vel[i] - self.truth_vel[i]) / dt for i in range(3)]
        self.truth_pos = pos
        self.truth_vel = vel
        self.truth_quat = quat
        self.truth_omega = omega
        self.truth_rpm = rpm
        if self.world_member is not None:
            self.world_member.update(self.now_ms, pos)
