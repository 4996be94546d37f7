"""The Mellinger kernel with each drone's effects in its step, for episode batches.

:class:`EffectsLoop` is a :class:`~cfrl.sim.kernel.ClosedLoop` whose physics steps go through
the one effects step (:class:`~cfrl.sim.effects_loop.EffectsStep`), with drones reset one by
one and members redrawn between episodes: the hover populations (closed-loop and low-level).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cfrl.control.setpoint import Setpoint
from cfrl.errors import ConfigError
from cfrl.model import CF2X
from cfrl.sim.effects import Actuator, Effects
from cfrl.sim.effects_loop import EffectsStep
from cfrl.sim.kernel import ClosedLoop, Snapshot
from cfrl.sim.numpy_backend import NumpyPhysics
from cfrl.sim.state import DroneState


@dataclass(frozen=True)
class EffectsSnapshot:
    """A :class:`Snapshot` with the effects' memory (filtered battery voltage V, last command,
    flight time s) of every drone."""

    loop: Snapshot
    v_filtered: np.ndarray
    u_last: np.ndarray
    flight_t: np.ndarray

    def where(self, rows: np.ndarray, other: EffectsSnapshot) -> EffectsSnapshot:
        r = np.asarray(rows, dtype=bool)
        return EffectsSnapshot(self.loop.where(r, other.loop), np.where(r, other.v_filtered, self.v_filtered),
                               np.where(r[:, None], other.u_last, self.u_last),
                               np.where(r, other.flight_t, self.flight_t))


class EffectsLoop(ClosedLoop):
    """The Mellinger kernel with each drone's effects between its command and its rotors
    (:class:`EffectsStep`), for episodes that reset drones one by one (the hover populations).

    ``step`` returns u, the command before the effects, so a held command (open-loop
    zero-order hold) goes through them again; ``force`` (wind) is kept until changed, drag
    added to it each step.  Without effects every step is :class:`ClosedLoop`'s own.
    """

    def __init__(self, n: int, gains: object, models: Sequence[CF2X], effects: Sequence[Effects],
                 ticks_per_step: int) -> None:
        super().__init__(n, "mellinger", gains, list(models), ticks_per_step=ticks_per_step)  # type: ignore[arg-type]
        self.base_force = np.zeros((n, 3))
        """The external force asked for (wind), N, before drag is added."""
        self.models, self.effects = list(models), list(effects)
        self.fx = EffectsStep(self, models, effects,
                              physics=lambda force, pwm: ClosedLoop.step(self, None, force, pwm))

    @property
    def act(self) -> Actuator:
        return self.fx.act

    @property
    def u_last(self) -> np.ndarray:
        return self.fx.u_last

    @u_last.setter
    def u_last(self, value: np.ndarray) -> None:
        self.fx.u_last = value

    @property
    def flight_t(self) -> np.ndarray:
        """Each drone's time since its episode began, s (the battery model's drop)."""
        return self.fx.flight_t

    def set_members(self, rows: np.ndarray, models: Sequence[CF2X], effects: Sequence[Effects]) -> None:
        """Drones ``rows`` (bool (n,)) become the given members (one per selected row); the
        physics is rebuilt with the new constants, every drone's state kept."""
        rows = np.asarray(rows, dtype=bool)
        idx = np.flatnonzero(rows)
        ms, es = list(self.fx.models), list(self.fx.effects)
        for j, i in enumerate(idx):
            ms[i], es[i] = models[j], effects[j]
        old = self.physics
        new = NumpyPhysics(n=self.n, dt=self.dt, model=ms, fused=self.fused)
        new.reset(old.state())
        new.external_force = old.external_force
        self.physics = new
        self.models, self.effects = ms, es
        self.fx.members(ms, es, self.fx.act.v_filtered)

    def battery_volts(self) -> np.ndarray:
        """Each drone's loaded battery voltage (n,) V: rest voltage, less the load of its last
        command and the drop over its own flight time (:meth:`Actuator.battery_model`)."""
        return self.fx.battery_volts()

    def step(self, sp: Setpoint | None, force: np.ndarray | None = None,
             pwm: np.ndarray | None = None) -> np.ndarray:
        if not self.fx.any_effects:
            return super().step(sp, force, pwm)
        if pwm is None:
            if sp is None:
                raise ConfigError("a closed-loop step needs a setpoint or a PWM command")
            pwm = self.command(sp)
        if force is not None:
            self.base_force = np.asarray(force, dtype=float)
        self.fx.step(pwm, force=self.base_force)
        return self.fx.u_last

    def reset(self, rows: np.ndarray, state: DroneState) -> None:
        super().reset(rows, state)
        self.fx.reset(rows)

    def snapshot(self) -> EffectsSnapshot:  # type: ignore[override]
        return EffectsSnapshot(super().snapshot(), self.fx.act.v_filtered.copy(), self.fx.u_last.copy(),
                               self.fx.flight_t.copy())

    def restore(self, snap: EffectsSnapshot, rows: np.ndarray) -> None:  # type: ignore[override]
        super().restore(snap.loop, rows)
        r = np.asarray(rows, dtype=bool)
        fx = self.fx
        fx.act.v_filtered = np.where(r, snap.v_filtered, fx.act.v_filtered)
        fx.u_last = np.where(r[:, None], snap.u_last, fx.u_last)
        fx.flight_t = np.where(r, snap.flight_t, fx.flight_t)
