"""TD3 (stable-baselines3) over the gain-tuning env: from random gains to a tuned set.

:func:`train` runs SB3's TD3 on :class:`~cfrl.rl.tune.env.GainTuneVecEnv` with the
hyperparameters of a :class:`~cfrl.rl.tune.config.TuneConfig` and returns the tuned gain set
(the deterministic actor at the nominal start), the random-initial set (the first warm-up
flight TD3 flew) and the actor's weights as plain tensors.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from cfrl.control.gains import MellingerGains
from cfrl.errors import ConfigError
from cfrl.rl.common.td3 import make_td3
from cfrl.rl.tune.config import TuneConfig
from cfrl.rl.tune.env import GainMap, GainTuneVecEnv

TRAIN_THREADS = 1
"""torch's intra-op threads while tune trains (what its manifests record)."""

Progress = Callable[[int, int], None]
"""Called as ``progress(timesteps_done, timesteps_total)`` while training."""
RandomInitial = Callable[[MellingerGains], None]
"""Called once, as soon as it is known, with the random-initial set (the first warm-up flight's:
the same set :attr:`TrainResult.random_initial` holds, unless the replay buffer wraps)."""


@dataclass
class TrainResult:
    """What a TD3 tuning run produced.  Actions are in [-1, 1]¹² (``REPORT_GAIN_NAMES``)."""

    tuned: MellingerGains
    tuned_action: np.ndarray
    random_initial: MellingerGains
    random_action: np.ndarray
    timesteps: int
    """Transitions (flights) actually collected."""
    wall_s: float
    """Wall time of the training, s."""
    curve: list[dict[str, float]] = field(default_factory=list)
    """Per env step: ``timesteps`` so far, ``mean`` and ``best`` reward of its flights."""
    actor_state: dict[str, torch.Tensor] = field(default_factory=dict)
    """The actor network's state dict (plain tensors; no pickle needed to reload)."""

    def actor_safetensors(self) -> bytes:
        """The actor's weights as a safetensors file (loads without unpickling)."""
        from safetensors.torch import save

        return save({k: v.contiguous() for k, v in self.actor_state.items()})


class _ProgressCallback(BaseCallback):
    def __init__(self, progress: Progress | None, total: int, gmap: GainMap,
                 on_random: RandomInitial | None = None) -> None:
        super().__init__()
        self._progress = progress
        self._total = total
        self._gmap = gmap
        self._on_random = on_random

    def _on_step(self) -> bool:
        if self._on_random is not None:
            buf = self.model.replay_buffer
            if buf.pos > 0 or buf.full:  # the first step's flights are stored from the second on
                self._on_random(self._gmap.gains(np.asarray(buf.actions[0, 0], dtype=float)))
                self._on_random = None
        if self._progress is not None:
            self._progress(min(self.num_timesteps, self._total), self._total)
        return True


def train(config: TuneConfig, seed: int = 0, progress: Progress | None = None,
          on_random: RandomInitial | None = None) -> TrainResult:
    """Tune the gains with TD3 as ``config`` says; deterministic for a given ``seed``.

    ``on_random`` hears the random-initial set while training goes on (to judge it meanwhile)."""
    td3 = config.td3
    if td3.timesteps < td3.n_envs:
        raise ConfigError(f"timesteps ({td3.timesteps}) must be at least n_envs ({td3.n_envs}); "
                          "TuneConfig.with_timesteps adapts n_envs")
    threads = torch.get_num_threads()
    # Networks of 50 units gain nothing from intra-op threads on a shared 2-core machine,
    # and one thread keeps runs bit-for-bit repeatable.
    torch.set_num_threads(TRAIN_THREADS)
    t0 = time.perf_counter()
    try:
        env = GainTuneVecEnv(config.env, n=td3.n_envs, seed=seed)
        model = make_td3(env, td3, seed)
        # SB3 counts n_envs transitions per env step; stop at the budget, not past it.
        rounds = -(-td3.timesteps // td3.n_envs)
        model.learn(total_timesteps=rounds * td3.n_envs,
                    callback=_ProgressCallback(progress, rounds * td3.n_envs, env.flights.gain_map,
                                               on_random))
        obs = env.flights.nominal_obs()
        tuned_action, _ = model.predict(obs, deterministic=True)
        # The buffer stores the actions actually flown; entry 0 is the first warm-up sample.
        random_action = np.asarray(model.replay_buffer.actions[0, 0], dtype=float)
        actor_state = {k: v.detach().clone() for k, v in model.actor.state_dict().items()}
        curve = []
        for i, r in enumerate(env.history):
            curve.append({"timesteps": (i + 1) * td3.n_envs, "mean": float(np.mean(r)),
                          "best": float(np.max(r))})
        gmap = env.flights.gain_map
        return TrainResult(
            tuned=gmap.gains(tuned_action), tuned_action=np.asarray(tuned_action, dtype=float),
            random_initial=gmap.gains(random_action), random_action=random_action,
            timesteps=int(model.num_timesteps), wall_s=time.perf_counter() - t0,
            curve=curve, actor_state=actor_state,
        )
    finally:
        torch.set_num_threads(threads)
