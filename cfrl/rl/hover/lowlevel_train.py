"""The low-level learners behind one call: TD3 (:mod:`cfrl.rl.hover.td3_torch`) or PPO
(:mod:`cfrl.rl.hover.ppo_torch`, which builds on TD3's training-run bookkeeping), as the
learner config's ``algo`` says."""

from __future__ import annotations

from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig, LowLevelTrainConfig
from cfrl.rl.hover.ppo_torch import train_ppo
from cfrl.rl.hover.td3_torch import LowLevelOutcome, Progress, Simulation, train_td3


def train_lowlevel(env: LowLevelEnvConfig, cfg: LowLevelTrainConfig, seed: int = 0,
                   progress: Progress | None = None, sim: Simulation | None = None) -> LowLevelOutcome:
    """Train with ``cfg.algo`` until converged, out of timesteps or out of wall time; ``sim``
    replaces the env's own batch and evaluation flights (a population around a model)."""
    if cfg.algo == "ppo":
        return train_ppo(env, cfg, seed, progress, sim)
    return train_td3(env, cfg, seed, progress, sim)
