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

from collections.abc import Callable

import numpy as np

from cfrl.model import DEFAULT_MODEL
from cfrl.rl.common.registry import resolve_gains
from cfrl.rl.hover.batch import TICKS_PER_STEP, HoverBatch
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.eval import EpisodeResult, fly_episodes
from cfrl.rl.hover.vec_env import HoverVecEnv
from cfrl.sim.effects_batch import EffectsLoop
from cfrl.sim.models import NamedModel
from cfrl.sim.population import Population, Spread, sample

Redraw = Callable[[int], Population]
"""``k`` fresh members (a population of k) for the episodes about to start."""


def plain(pop: Population) -> bool:
    """Every member the report's CF2X without effects (what :class:`HoverBatch` flies)."""
    return all(m == DEFAULT_MODEL for m in pop.models) and not any(e.any for e in pop.effects)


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


def nominal_rollout(named: NamedModel) -> Callable[..., list[EpisodeResult]]:
    """:func:`cfrl.rl.hover.eval.rollout` on the model itself with its effects (training's
    periodic evaluations: early stopping and the kept weights judged on the model)."""
    nominal = sample(named.model, named.effects, 1, 0, Spread(), False)

    def fly(actor: Callable[[np.ndarray], np.ndarray], env: HoverEnvConfig, starts: np.ndarray,
            steps: int, arrive_m: float = 0.05, settle_steps: int = 0,
            max_time_s: float | None = None) -> list[EpisodeResult]:
        return population_rollout(actor, env, nominal, starts, steps, arrive_m, settle_steps, max_time_s)

    return fly
