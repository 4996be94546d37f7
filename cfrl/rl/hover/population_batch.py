"""Hover episodes on a population of drones around a calibrated model.

:class:`PopulationHoverBatch` is :class:`~cfrl.rl.hover.batch.HoverBatch` (the same task, the
same action execution, the same arrival freezing) where each drone of the batch is one member
of a :class:`~cfrl.sim.population.Population`: its own airframe constants (mass, thrust map,
motor lag) and its own identified effects between controller and rotors (battery sag and the
firmware's compensation, per-motor trim, linear drag; :mod:`cfrl.sim.effects`), as
:func:`cfrl.sim.population.run` flies them for the gain-set checks.  With ``redraw`` every
new episode of a drone flies a fresh member (training with ``--randomize``).

A population of one plain CF2X without effects is exactly :class:`HoverBatch` (its 2 ms
physics step); any other population flies the firmware's 1 ms loop, as the gain-set checks
and the tuning flights do (the 2 ms scheme does not fly a weaker thrust map).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cfrl.control.setpoint import Setpoint
from cfrl.errors import ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.rl.common.registry import resolve_gains
from cfrl.rl.hover.batch import TICKS_PER_STEP, HoverBatch
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.eval import EpisodeResult, fly_episodes
from cfrl.rl.hover.vec_env import HoverVecEnv
from cfrl.sim.effects import FW_FILTER_START_V, Actuator, Effects, drag_force
from cfrl.sim.kernel import ClosedLoop, Snapshot
from cfrl.sim.numpy_backend import NumpyPhysics
from cfrl.sim.population import Population
from cfrl.sim.state import DroneState

Redraw = Callable[[int], Population]
"""``k`` fresh members (a population of k) for the episodes about to start."""


def plain(pop: Population) -> bool:
    """Every member the report's CF2X without effects (what :class:`HoverBatch` flies)."""
    return all(m == DEFAULT_MODEL for m in pop.models) and not any(e.any for e in pop.effects)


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


def _finite(x: np.ndarray) -> np.ndarray:
    """A float copy of ``x`` with NaN as 0 and ±inf as the largest floats: ``np.nan_to_num``,
    which costs three passes and a type lookup even on finite arrays (a fifth of a population
    evaluation's time at n = 2, three calls per physics step); finite ones take one check."""
    a = np.array(x, dtype=float)
    if not np.isfinite(a).all():
        np.nan_to_num(a, copy=False)
    return a


class EffectsLoop(ClosedLoop):
    """The Mellinger kernel with each drone's effects between its command and its rotors.

    A step: the controller's command u (or the PWM given), the battery's loaded voltage from
    the member's battery model at its flight time, the firmware's compensation and the
    member's battery sag and trim (:class:`Actuator`), then the physics with the member's
    linear drag −m·k·v added to the external force.  ``step`` returns u, the command before
    the effects, so a held command (open-loop zero-order hold) goes through them again.
    Without effects every step is :class:`ClosedLoop`'s own.
    """

    def __init__(self, n: int, gains: object, models: Sequence[CF2X], effects: Sequence[Effects],
                 ticks_per_step: int) -> None:
        super().__init__(n, "mellinger", gains, list(models), ticks_per_step=ticks_per_step)  # type: ignore[arg-type]
        self.base_force = np.zeros((n, 3))
        """The external force asked for (wind), N, before drag is added."""
        self.u_last = np.zeros((n, 4))
        self.flight_t = np.zeros(n)
        """Each drone's time since its episode began, s (the battery model's drop)."""
        self._members(list(models), list(effects), np.full(n, FW_FILTER_START_V))

    def _members(self, models: list[CF2X], effects: list[Effects], v_filtered: np.ndarray) -> None:
        self.models, self.effects = models, effects
        self.act = Actuator(effects, self.dt, models)  # models: for a thrust curve's map
        self.act.v_filtered = np.array(v_filtered, dtype=float)
        self.any_effects = any(e.any for e in effects)
        self.drag_k = np.array([e.drag_k for e in effects], dtype=float)
        self.mass = np.array([m.mass for m in models], dtype=float)

    def set_members(self, rows: np.ndarray, models: Sequence[CF2X], effects: Sequence[Effects]) -> None:
        """Drones ``rows`` (bool (n,)) become the given members (one per selected row); the
        physics is rebuilt with the new constants, every drone's state kept."""
        rows = np.asarray(rows, dtype=bool)
        idx = np.flatnonzero(rows)
        ms, es = list(self.models), list(self.effects)
        for j, i in enumerate(idx):
            ms[i], es[i] = models[j], effects[j]
        old = self.physics
        new = NumpyPhysics(n=self.n, dt=self.dt, model=ms, fused=self.fused)
        new.reset(old.state())
        new.external_force = old.external_force
        self.physics = new
        self._members(ms, es, self.act.v_filtered)

    def battery_volts(self) -> np.ndarray:
        """Each drone's loaded battery voltage (n,) V: rest voltage, less the load of its last
        command and the drop over its own flight time (:meth:`Actuator.battery_model`)."""
        return self.act.battery_model(self.u_last, self.flight_t)

    def step(self, sp: Setpoint | None, force: np.ndarray | None = None,
             pwm: np.ndarray | None = None) -> np.ndarray:
        if not self.any_effects:
            return super().step(sp, force, pwm)
        if pwm is None:
            if sp is None:
                raise ConfigError("a closed-loop step needs a setpoint or a PWM command")
            pwm = self.command(sp)
        u = _finite(pwm)
        _, seen = self.act.step(u, self.battery_volts())
        self.u_last = u
        if force is not None:
            self.base_force = np.asarray(force, dtype=float)
        total = self.base_force
        if self.drag_k.any():
            total = total + drag_force(self.physics.state().vel, 1.0, self.drag_k) * self.mass[:, None]
        super().step(None, _finite(total), pwm=_finite(seen))
        self.flight_t = self.flight_t + self.dt
        return u

    def reset(self, rows: np.ndarray, state: DroneState) -> None:
        super().reset(rows, state)
        rows = np.asarray(rows, dtype=bool)
        self.act.v_filtered[rows] = FW_FILTER_START_V
        self.u_last[rows] = 0.0
        self.flight_t[rows] = 0.0

    def snapshot(self) -> EffectsSnapshot:  # type: ignore[override]
        return EffectsSnapshot(super().snapshot(), self.act.v_filtered.copy(), self.u_last.copy(),
                               self.flight_t.copy())

    def restore(self, snap: EffectsSnapshot, rows: np.ndarray) -> None:  # type: ignore[override]
        super().restore(snap.loop, rows)
        r = np.asarray(rows, dtype=bool)
        self.act.v_filtered = np.where(r, snap.v_filtered, self.act.v_filtered)
        self.u_last = np.where(r[:, None], snap.u_last, self.u_last)
        self.flight_t = np.where(r, snap.flight_t, self.flight_t)


class PopulationHoverBatch(HoverBatch):
    """:class:`HoverBatch` with drone i flying member i of ``pop`` (see the module notes).

    ``redraw(k)``, when given, supplies fresh members for the k episodes each reset starts.
    The pure-rl action stays around the nominal (member 0) hover PWM: a policy does not know
    which member it flies.
    """

    def __init__(self, cfg: HoverEnvConfig, pop: Population, seed: int | None = None,
                 redraw: Redraw | None = None) -> None:
        self.pop = pop
        self._redraw = redraw
        self._ready = False
        super().__init__(cfg, n=len(pop), seed=seed, model=pop.models[0])
        ticks = TICKS_PER_STEP if plain(pop) and redraw is None else 1
        gains = resolve_gains(cfg.gains)[1]
        self.loop = EffectsLoop(self.n, gains, pop.models, pop.effects, ticks)
        self.dt = self.loop.dt
        self.inner = int(round(cfg.period_s / self.dt))
        self._ready = True
        self.reset(np.ones(self.n, dtype=bool))

    def reset(self, rows: np.ndarray, starts: np.ndarray | None = None) -> np.ndarray:
        if not self._ready:
            return super().reset(rows, starts)
        rows = np.asarray(rows, dtype=bool)
        k = int(rows.sum())
        if k and self._redraw is not None:
            fresh = self._redraw(k)
            loop: EffectsLoop = self.loop  # type: ignore[assignment]
            loop.set_members(rows, fresh.models, fresh.effects)
            self.pop = Population(loop.models, loop.effects, self.pop.seed, self.pop.spread)
        obs = super().reset(rows, starts)
        if k:
            # in the air each member's rotors start at its own hover speed (HoverBatch: the
            # nominal model's)
            s = self.phys.state().copy()
            air = rows & (s.pos[:, 2] > self.model.collision_half_height)
            s.rpm[air] = np.array([m.hover_rpm for m in self.pop.models])[air, None]
            self.phys.reset(s)
        return obs


class PopulationVecEnv(HoverVecEnv):
    """:class:`HoverVecEnv` whose every episode flies a fresh member from ``redraw``."""

    def __init__(self, cfg: HoverEnvConfig, n: int, redraw: Redraw, seed: int | None = None,
                 stagger: bool = True) -> None:
        super().__init__(cfg, n, seed=seed, stagger=stagger)
        self.core = PopulationHoverBatch(cfg, redraw(n), seed=seed, redraw=redraw)


def population_rollout(actor: Callable[[np.ndarray], np.ndarray], env: HoverEnvConfig, pop: Population,
                       starts: np.ndarray, steps: int, arrive_m: float = 0.05,
                       settle_steps: int = 0, max_time_s: float | None = None) -> list[EpisodeResult]:
    """Every member of ``pop`` flies one episode of ``steps`` actions from each start (S, 3),
    all in one batch; results start-major (start s, member i at s · len(pop) + i).  As
    :func:`cfrl.rl.hover.eval.rollout`: no disturbance beyond ``env.disturbance``, no noise;
    ``settle_steps`` and ``max_time_s`` as :func:`~cfrl.rl.hover.eval.fly_episodes`'."""
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    m = len(pop)
    big = Population(pop.models * len(starts), pop.effects * len(starts), pop.seed, pop.spread)
    per = np.repeat(starts, m, axis=0)
    batch = PopulationHoverBatch(env.replace(max_steps=steps, start_low=None, start_high=None), big, seed=0)
    obs = batch.reset(np.ones(len(big), dtype=bool), per)
    return fly_episodes(batch, obs, per, np.asarray(env.target, dtype=float), actor, steps, arrive_m,
                        settle_steps, max_time_s=max_time_s)
