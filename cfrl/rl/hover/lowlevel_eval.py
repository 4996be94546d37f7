"""Deterministic evaluation episodes of a low-level policy on the nominal drone.

Same metrics and :class:`~cfrl.rl.hover.eval.EpisodeResult` as the position-delta approaches
(final distance, time to reach, the report's reward per step, trajectory), so tables, plots
and the robustness study treat every approach alike.  Plus the length-independent figure
:func:`mean_distance`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cfrl.rl.hover.eval import EpisodeResult, fly_episodes
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
from cfrl.rl.hover.lowlevel_env import LowLevelBatch

Actor = Callable[[np.ndarray], np.ndarray]
"""Observations (N, obs_dim) → actions (N, 4) in [−1, 1]."""

MEAN_DISTANCE_HORIZON_S = 10.0
"""Flight time over which :func:`mean_distance` averages, s."""


def mean_distance(ep: EpisodeResult, target: np.ndarray, horizon_s: float = MEAN_DISTANCE_HORIZON_S
                  ) -> float:
    """Time-averaged distance to the target over the first ``horizon_s`` s of flight, m.

    Independent of how long an action lasts and of how many actions an episode has (unlike
    the report's reward per step): the trajectory is held at its last point after it ends,
    and each sample counts for the time until the next one.
    """
    t = np.asarray(ep.t, dtype=float)
    d = np.linalg.norm(np.asarray(ep.pos) - np.asarray(target, dtype=float), axis=1)
    edges = np.minimum(np.append(t, horizon_s), horizon_s)
    widths = np.diff(edges)
    # sample i holds from t[i] to t[i+1]; the last holds to the horizon
    total = float(np.sum(np.clip(widths, 0.0, None) * d))
    return total / horizon_s


def rollout(actor: Actor, env: LowLevelEnvConfig, starts: np.ndarray, steps: int,
            arrive_m: float = 0.05, wind_n: np.ndarray | None = None,
            settle_steps: int = 0) -> list[EpisodeResult]:
    """One episode of ``steps`` actions from each start (K, 3), level and still, nominal
    drone (no randomisation), no exploration noise.  A crashed episode stops there.  With
    ``settle_steps`` > 0 an episode also ends once it has stayed within ``arrive_m`` that
    many actions (cheaper checks during training)."""
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    k = starts.shape[0]
    batch = LowLevelBatch(env.replace(max_steps=steps), n=k, seed=0, randomise=False)
    if wind_n is not None:
        batch.wind_n = np.array(np.broadcast_to(np.asarray(wind_n, dtype=float), (k, 3)))
    batch.reset(np.ones(k, dtype=bool), starts)
    return fly_episodes(batch, batch.observe(), starts, batch.target, actor, steps, arrive_m,
                        settle_steps, reward_of=lambda _, info: info["report_reward"])
