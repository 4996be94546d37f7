"""Evaluate a hover policy: batched deterministic episodes from chosen starts.

The metrics are the report's and the issue's: final distance to the target (m), time to
reach it (first time within ``arrive_m``, s of simulated flight), expected reward per step
(the mean of the report's reward over the episode), and the trajectory for the 3D plot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from cfrl.rl.hover.batch import HoverBatch
from cfrl.rl.hover.config import HoverEnvConfig

Actor = Callable[[np.ndarray], np.ndarray]
"""Observations (N, 12) → actions (N, k), or (N,) primitive indices."""


@dataclass
class EpisodeResult:
    """One evaluation episode.  ``t`` (T,) s and ``pos`` (T, 3) m start with the start."""

    start: tuple[float, float, float]
    final_distance_m: float
    time_to_reach_s: float | None
    reward_per_step: float
    steps: int
    crashed: bool
    t: np.ndarray
    pos: np.ndarray

    def summary(self) -> dict[str, Any]:
        return {"start": list(self.start), "final_distance_m": self.final_distance_m,
                "time_to_reach_s": self.time_to_reach_s, "reward_per_step": self.reward_per_step,
                "steps": self.steps, "crashed": self.crashed,
                "flight_time_s": float(self.t[-1])}


class EpisodeBatch(Protocol):
    """What :func:`fly_episodes` needs of a batch of hover episodes (:class:`HoverBatch`,
    :class:`~cfrl.rl.hover.lowlevel_env.LowLevelBatch`)."""

    time_s: np.ndarray
    phys: Any

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any, dict[str, Any]]:
        ...


def fly_episodes(batch: EpisodeBatch, obs: np.ndarray, starts: np.ndarray, target: np.ndarray,
                 actor: Callable[[np.ndarray], np.ndarray], steps: int, arrive_m: float,
                 settle_steps: int = 0,
                 reward_of: Callable[[np.ndarray, dict[str, Any]], np.ndarray] = lambda r, info: r,
                 max_time_s: float | None = None) -> list[EpisodeResult]:
    """The evaluation loop every hover approach shares: up to ``steps`` actions on a batch
    just reset to ``starts`` (K, 3) m (its first observation ``obs``), the report's metrics
    per episode.

    ``reward_of(reward, info)`` picks the per-step reward the report scores (K,).  An episode
    that crashes stops there (its reward per step counts the steps it flew); with
    ``settle_steps`` > 0 it also ends once it has stayed within ``arrive_m`` of ``target`` for
    that many consecutive actions; with ``max_time_s`` once its episode time reaches that (s:
    a closed-loop action lasts until the drone arrives or times out, so a number of actions is
    not a length of flight).  A finished episode's trace holds its last point.
    """
    k = starts.shape[0]
    alive = np.ones(k, dtype=bool)
    crashed = np.zeros(k, dtype=bool)
    total = np.zeros(k)
    flown = np.zeros(k, dtype=np.int64)
    reach = np.full(k, np.nan)
    t_log = [batch.time_s.copy()]
    p_log = [np.array(batch.phys.state().pos)]
    reach[np.linalg.norm(p_log[0] - target, axis=1) <= arrive_m] = 0.0
    inside = np.zeros(k, dtype=np.int64)
    for _ in range(steps):
        obs, reward, term, _, info = batch.step(actor(obs))
        gained = reward_of(reward, info)
        total[alive] += gained[alive]
        flown[alive] += 1
        crashed |= alive & term
        pos = np.array(batch.phys.state().pos)
        t_log.append(np.where(alive, batch.time_s, t_log[-1]))
        p_log.append(np.where(alive[:, None], pos, p_log[-1]))
        first = alive & np.isnan(reach) & (info["distance_m"] <= arrive_m)
        reach[first] = batch.time_s[first]
        alive &= ~term
        inside = np.where(info["distance_m"] <= arrive_m, inside + 1, 0)
        if settle_steps > 0:
            alive &= inside < settle_steps
        if max_time_s is not None:
            alive &= batch.time_s < max_time_s - 1e-9
        if not alive.any():
            break
    t_arr = np.stack(t_log, axis=1)
    p_arr = np.stack(p_log, axis=1)
    return [EpisodeResult(
        start=tuple(float(v) for v in starts[i]),  # type: ignore[arg-type]
        final_distance_m=float(np.linalg.norm(p_arr[i, -1] - target)),
        time_to_reach_s=None if np.isnan(reach[i]) else float(reach[i]),
        reward_per_step=float(total[i] / max(flown[i], 1)),
        steps=int(flown[i]), crashed=bool(crashed[i]), t=t_arr[i], pos=p_arr[i]) for i in range(k)]


def rollout(actor: Actor, env: HoverEnvConfig, starts: np.ndarray, steps: int,
            arrive_m: float = 0.05, settle_steps: int = 0,
            wind_n: np.ndarray | None = None) -> list[EpisodeResult]:
    """Fly one episode of ``steps`` actions from each start (K, 3) at once.

    No disturbance beyond ``env.disturbance`` and ``wind_n`` (a constant world-frame force
    (K, 3), N, on each episode), no exploration noise.  An episode that
    crashes stops there (its reward per step counts the steps it flew).  With
    ``settle_steps`` > 0 an episode also ends once the drone has stayed within ``arrive_m``
    for that many consecutive actions (a cheaper check used during training).
    """
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    k = starts.shape[0]
    batch = HoverBatch(env.replace(max_steps=steps, start_low=None, start_high=None), n=k, seed=0)
    if wind_n is not None:
        batch.wind_n = np.array(np.broadcast_to(np.asarray(wind_n, dtype=float), (k, 3)))
    obs = batch.reset(np.ones(k, dtype=bool), starts)
    return fly_episodes(batch, obs, starts, np.asarray(env.target, dtype=float), actor, steps,
                        arrive_m, settle_steps)
