"""Train a hover policy with TD3 (or DQN for the discrete approach) on batched envs.

Periodic deterministic evaluation builds the learning curve, keeps the best network seen
(the one being trained or its Polyak-averaged target copy, whichever ends its worst episode
closer to the target) and stops training early once every evaluation episode ends within
``goal_tol_m`` of the target in ``patience`` consecutive evaluations.
The evaluation starts are the training start and a few seeded draws from the training start
box, never the unseen starts the final evaluation adds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.rl.common.policy import Mlp, mlp_from_sb3, sb3_network
from cfrl.rl.common.side import Side
from cfrl.rl.common.td3 import make_td3
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.eval import EpisodeResult, rollout
from cfrl.rl.hover.train_config import HoverTrainConfig
from cfrl.rl.hover.vec_env import HoverVecEnv

Progress = Callable[[int, int, dict[str, Any]], None]
"""Called with (timesteps so far, timestep budget, latest figures) after every batched step."""


@dataclass
class CurvePoint:
    """One row of the learning curve."""

    timesteps: int
    wall_s: float
    train_reward_per_step: float
    """Mean reward of the training transitions (exploration noise included) since the
    previous row."""
    eval_reward_per_step: float
    eval_final_distance_max_m: float
    eval_final_distance_mean_m: float

    def row(self) -> dict[str, float]:
        return dict(self.__dict__)


@dataclass
class TrainOutcome:
    """A finished training run (nothing written to disk yet)."""

    model: Any
    net: Mlp
    env: HoverEnvConfig
    train: HoverTrainConfig
    seed: int
    timesteps: int
    wall_s: float
    converged: bool
    converged_at: int | None
    curve: list[CurvePoint]
    eval_starts: np.ndarray
    last_eval: list[EpisodeResult]
    hover_pwm: float
    gains_id: str
    gains_sha256: str
    best_at: int
    """Timestep of the evaluation whose network ``net`` is (the best: smallest worst-case
    final distance, later ones winning ties); ``model`` is the last, for resuming."""
    best_network: str
    """``current`` (the network being trained) or ``target`` (its Polyak-averaged copy)."""
    export_check: float
    """Largest difference between ``net`` and its SB3 model's own prediction."""


def _export_diff(model: Any, target: bool, net: Mlp, starts: np.ndarray) -> float:
    """Largest difference between the exported network's outputs and the torch network's."""
    import torch

    rng = np.random.default_rng(0)
    probe = np.concatenate([np.c_[starts, np.zeros((len(starts), 9))],
                            rng.normal(scale=[1.0] * 3 + [0.1] * 9, size=(32, 12))]).astype(np.float32)
    seq, _ = sb3_network(model, target)
    with torch.no_grad():
        theirs = seq(torch.as_tensor(probe)).numpy()
    return float(np.max(np.abs(net(probe) - theirs)))


def _rollout_candidates(nets: dict[str, Mlp], approach: str, env: HoverEnvConfig, starts: np.ndarray,
                        steps: int, arrive_m: float, settle: int,
                        fly: Callable[..., list[EpisodeResult]] = rollout,
                        side: Side | None = None) -> dict[str, list[EpisodeResult]]:
    """Evaluate several networks in one batch (a batched step costs about the same for 10
    drones as for 5), each from every start; with ``side`` running a second process, the
    last network flies there in a batch of its own meanwhile (every drone of a batch flies
    alone: the same episodes, in half the time)."""
    names = list(nets)
    k = len(starts)
    there = None
    if side is not None and side.parallel and fly is rollout and len(names) > 1:
        there = side.submit(fly_network, nets[names[-1]], approach, env, starts, steps, arrive_m, settle)
        names = names[:-1]
    acts = [actor_of(nets[n], approach) for n in names]

    def actor(obs: np.ndarray) -> np.ndarray:
        return np.concatenate([a(obs[i * k:(i + 1) * k]) for i, a in enumerate(acts)])

    res = fly(actor, env, np.tile(starts, (len(names), 1)), steps, arrive_m, settle_steps=settle)
    out = {n: res[i * k:(i + 1) * k] for i, n in enumerate(names)}
    if there is not None:
        out[list(nets)[-1]] = there.result()
    return out


def fly_network(net: Mlp, approach: str, env: HoverEnvConfig, starts: np.ndarray, steps: int,
                arrive_m: float, settle: int) -> list[EpisodeResult]:
    """:func:`rollout` of one exported network's deterministic actions from ``starts``."""
    return rollout(actor_of(net, approach), env, starts, steps, arrive_m, settle_steps=settle)


def actor_of(net: Mlp, approach: str) -> Callable[[np.ndarray], np.ndarray]:
    """Deterministic actions from an exported network (argmax for discrete)."""
    if approach == "discrete":
        return lambda obs: np.argmax(net(obs), axis=-1)
    return lambda obs: np.clip(net(obs), -1.0, 1.0)


def training_eval_starts(env: HoverEnvConfig, k: int, seed: int) -> np.ndarray:
    """The configured start plus ``k`` seeded draws from the training start box."""
    starts = [np.asarray(env.start, dtype=float)]
    if k and env.start_low is not None and env.start_high is not None:
        rng = np.random.default_rng(seed + 7919)
        starts += list(rng.uniform(env.start_low, env.start_high, size=(k, 3)))
    return np.stack(starts)


def make_model(venv: HoverVecEnv, cfg: HoverTrainConfig, seed: int) -> Any:
    """The SB3 learner for ``cfg`` on ``venv``: TD3 (:func:`make_td3`) or DQN, which shares
    TD3's off-policy settings (learning rate, buffer, batches, network)."""
    if cfg.algo == "dqn":
        td3 = cfg.td3()
        common = dict(learning_rate=td3.learning_rate_schedule(), buffer_size=cfg.buffer_size,
                      learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, gamma=cfg.gamma,
                      train_freq=(cfg.train_freq, "step"), gradient_steps=cfg.gradient_steps,
                      policy_kwargs={"net_arch": list(cfg.net_arch), "activation_fn": td3.activation_fn()},
                      seed=seed, device="cpu", verbose=0)
        from stable_baselines3 import DQN

        return DQN("MlpPolicy", venv, exploration_fraction=cfg.exploration_fraction,
                   exploration_final_eps=cfg.exploration_final_eps,
                   # SB3 counts this in transitions and divides by the number of envs itself
                   target_update_interval=cfg.target_update_interval,
                   **common)
    return make_td3(venv, cfg.td3(), seed)


def train(env: HoverEnvConfig, cfg: HoverTrainConfig, seed: int = 0,
          progress: Progress | None = None, venv: HoverVecEnv | None = None,
          eval_rollout: Callable[..., list[EpisodeResult]] = rollout,
          side: Side | None = None) -> TrainOutcome:
    """Train until converged or out of timesteps; return the model and its curve.

    ``venv`` replaces the training envs (``cfg.n_envs`` of them; a population around a
    calibrated model) and ``eval_rollout`` (:func:`rollout`'s signature) the periodic
    evaluations' flights; ``side`` (:mod:`cfrl.rl.common.side`) flies half of each periodic
    evaluation on the second core (the same episodes)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(cfg.torch_threads)
    venv = venv if venv is not None else HoverVecEnv(env, cfg.n_envs, seed=seed)
    model = make_model(venv, cfg, seed)
    starts = training_eval_starts(env, cfg.eval_random_starts, seed)
    curve: list[CurvePoint] = []
    state: dict[str, Any] = {"streak": 0, "converged_at": None, "next_eval": cfg.first_eval or cfg.eval_every,
                             "next_row": cfg.curve_every, "seen": 0, "reward_sum": 0.0, "best": None,
                             "last_eval_at": None}
    t0 = time.perf_counter()
    nan = float("nan")

    def train_reward() -> float:
        """Mean training reward per transition since the previous curve row."""
        steps = venv.total_steps - state["seen"]
        r = (venv.reward_sum - state["reward_sum"]) / steps if steps else nan
        state["seen"], state["reward_sum"] = venv.total_steps, venv.reward_sum
        return r

    def evaluate(timesteps: int, row: CurvePoint | None = None) -> None:
        # the current network and its Polyak-averaged target copy (a smoothed policy) are
        # both candidates for the weights kept; the curve follows the current one
        nets = {"current": mlp_from_sb3(model), "target": mlp_from_sb3(model, target=True)}
        runs = _rollout_candidates(nets, env.approach, env, starts, cfg.eval_steps, cfg.goal_tol_m,
                                   cfg.eval_settle_steps, eval_rollout, side)
        res = runs["current"]
        state["last_eval_at"] = timesteps
        finals = np.array([r.final_distance_m for r in res])
        curve.append(CurvePoint(timesteps, time.perf_counter() - t0,
                                train_reward() if row is None else row.train_reward_per_step,
                                float(np.mean([r.reward_per_step for r in res])),
                                float(finals.max()), float(finals.mean())))
        scores = {}
        for name, r in runs.items():
            worst = max(e.final_distance_m for e in r)
            scores[name] = float("inf") if any(e.crashed for e in r) else worst
        pick = min(scores, key=lambda n: scores[n])
        ok = scores[pick] < cfg.goal_tol_m
        state["streak"] = state["streak"] + 1 if ok else 0
        if state["best"] is None or scores[pick] <= state["best"][0]:
            # keep the best evaluated network (as SB3's EvalCallback keeps its best model),
            # checked against the torch network it came from while that still exists
            diff = _export_diff(model, pick == "target", nets[pick], starts)
            state["best"] = (scores[pick], timesteps, nets[pick], diff, runs[pick], pick)
        if state["streak"] >= cfg.patience and state["converged_at"] is None:
            state["converged_at"] = timesteps

    class _Loop(BaseCallback):
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n >= state["next_eval"]:
                state["next_eval"] += cfg.eval_every
                state["next_row"] = n + cfg.curve_every
                evaluate(n)
            elif n >= state["next_row"]:
                # a training-only row: cheap, so the curve is not limited to the evaluations
                state["next_row"] = n + cfg.curve_every
                curve.append(CurvePoint(n, time.perf_counter() - t0, train_reward(), nan, nan, nan))
            if progress is not None:
                evals = [c for c in curve if np.isfinite(c.eval_final_distance_max_m)]
                p = evals[-1] if evals else None
                progress(n, cfg.timesteps, {"eval_final_distance_max_m": p.eval_final_distance_max_m
                                            if p else None, "streak": state["streak"]})
            out_of_time = cfg.max_wall_s is not None and time.perf_counter() - t0 > cfg.max_wall_s
            return state["converged_at"] is None and not out_of_time

    model.learn(total_timesteps=cfg.timesteps, callback=_Loop(), progress_bar=False)
    done = int(model.num_timesteps)
    if state["last_eval_at"] != done:
        # the last row may be a training-only one at this very timestep: evaluate into it
        evaluate(done, curve.pop() if curve and curve[-1].timesteps == done else None)
    wall = time.perf_counter() - t0
    _, best_at, net, diff, res, which = state["best"]
    return TrainOutcome(model=model, net=net, env=env, train=cfg, seed=seed, timesteps=done, wall_s=wall,
                        converged=state["converged_at"] is not None, converged_at=state["converged_at"],
                        curve=curve, eval_starts=starts, last_eval=res, hover_pwm=venv.core.hover_pwm,
                        gains_id=venv.core.gains_id, gains_sha256=venv.core.gains_sha256,
                        best_at=best_at, best_network=which, export_check=diff)
