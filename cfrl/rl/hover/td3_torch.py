"""TD3 written directly in torch for the low-level hover task.

Why not stable-baselines3 here: with 256 episodes a batched env step costs ~2 ms, and SB3's
per-step machinery (VecEnv wrappers, dict infos, numpy↔torch copies of every buffer entry,
one callback per step) costs as much again; more to the point the asymmetric critic and the
curriculum need hooks SB3 does not have.  The SB3 path stays for the report's configuration.

The algorithm is TD3 as Fujimoto et al. describe it (clipped double Q, target policy
smoothing, delayed actor and target updates), with the critics of both twins in one batched
matmul so one gradient step is one call chain.  The actor sees :meth:`LowLevelBatch.observe`;
the critics also see :meth:`LowLevelBatch.privileged`.  Truncated episodes bootstrap;
crashes do not.

Periodic deterministic evaluations on the nominal drone (the preset's start plus seeded draws
from its training start box — never the held-out starts) give the learning curve and keep the
best actor (smallest worst-case final distance, no crash; later ones win ties).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.rl.common.policy import Mlp
from cfrl.rl.hover.eval import EpisodeResult
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig, LowLevelTrainConfig
from cfrl.rl.hover.lowlevel_env import LowLevelBatch
from cfrl.rl.hover.lowlevel_eval import rollout

Progress = Callable[[int, int, dict[str, Any]], None]
EvalRollout = Callable[..., list[EpisodeResult]]
"""As :func:`cfrl.rl.hover.lowlevel_eval.rollout`: (actor, env, starts, steps, arrive_m,
settle_steps=…) → episodes."""


@dataclass(frozen=True)
class Simulation:
    """What a low-level run trains and is evaluated on, when not the env's own
    :class:`LowLevelBatch` and nominal CF2X: ``batch(n, seed)`` the training episodes,
    ``rollout`` the periodic evaluations' flights (a population around a model:
    :mod:`cfrl.rl.hover.lowlevel_population`)."""

    batch: Callable[[int, int], LowLevelBatch]
    rollout: EvalRollout


@dataclass
class CurveRow:
    """One learning-curve row."""

    timesteps: int
    wall_s: float
    train_reward_per_step: float
    """The report's reward −‖pos − target‖² per training transition (exploration noise and
    randomisation included) since the previous row."""
    train_shaped_reward_per_step: float
    """The shaped reward the learner maximises, likewise."""
    curriculum: float
    eval_final_distance_max_m: float = float("nan")
    eval_final_distance_mean_m: float = float("nan")
    eval_reward_per_step: float = float("nan")
    """The report's reward −‖pos − target‖² per step of the evaluation episodes."""
    train_crashes: int = 0
    """Training episodes that crashed since the previous row."""
    eval_finals_m: list[float] = field(default_factory=list)
    """Final distance of each evaluation episode, m (−1: crashed); not in the CSV."""

    def row(self) -> dict[str, float]:
        return {k: v for k, v in self.__dict__.items() if k != "eval_finals_m"}


@dataclass
class LowLevelOutcome:
    """A finished training run (nothing on disk yet)."""

    net: Mlp
    env: LowLevelEnvConfig
    train: LowLevelTrainConfig
    seed: int
    timesteps: int
    wall_s: float
    converged: bool
    converged_at: int | None
    best_at: int
    curve: list[CurveRow]
    eval_starts: np.ndarray
    last_eval: list[EpisodeResult]
    hover_pwm: float
    profile_s: dict[str, float] = field(default_factory=dict)
    """Wall time by part: env stepping, gradient steps, evaluation, s."""


def training_eval_starts(env: LowLevelEnvConfig, k: int, seed: int) -> np.ndarray:
    """The preset's start plus ``k`` seeded draws from the training start box."""
    rng = np.random.default_rng(seed + 7919)
    return np.vstack([np.asarray(env.start, dtype=float),
                      rng.uniform(env.start_low, env.start_high, size=(k, 3))])


def _build(obs_dim: int, priv_dim: int, hidden: tuple[int, ...], act_dim: int) -> tuple[Any, Any]:
    import torch
    import torch.nn as nn

    class TwinCritic(nn.Module):
        """Two Q-networks evaluated in one batched matmul per layer."""

        def __init__(self, d_in: int) -> None:
            super().__init__()
            sizes = [d_in, *hidden, 1]
            self.w = nn.ParameterList()
            self.b = nn.ParameterList()
            for a, b in zip(sizes[:-1], sizes[1:], strict=True):
                bound = 1.0 / math.sqrt(a)  # torch's Linear initialisation
                self.w.append(nn.Parameter(torch.empty(2, a, b).uniform_(-bound, bound)))
                self.b.append(nn.Parameter(torch.empty(2, 1, b).uniform_(-bound, bound)))

        def forward(self, x: Any) -> Any:
            h = x.unsqueeze(0).expand(2, -1, -1)
            last = len(self.w) - 1
            for i, (w, b) in enumerate(zip(self.w, self.b, strict=True)):
                h = torch.baddbmm(b, h, w)
                if i < last:
                    h = torch.relu(h)
            return h.squeeze(-1)  # (2, B)

    layers: list[Any] = []
    d = obs_dim
    for width in hidden:
        layers += [nn.Linear(d, width), nn.ReLU()]
        d = width
    layers += [nn.Linear(d, act_dim), nn.Tanh()]
    return nn.Sequential(*layers), TwinCritic(obs_dim + priv_dim + act_dim)


def actor_to_mlp(actor: Any) -> Mlp:
    """The torch actor as the numpy :class:`Mlp` that is shipped and flown."""
    import torch.nn as nn

    lin = [m for m in actor if isinstance(m, nn.Linear)]
    return Mlp(tuple(m.weight.detach().numpy().astype(np.float32).copy() for m in lin),
               tuple(m.bias.detach().numpy().astype(np.float32).copy() for m in lin), "tanh", "relu")


class TrainingRun:
    """What both low-level learners (TD3 here, PPO in :mod:`cfrl.rl.hover.ppo_torch`) keep
    besides their networks: the curriculum schedule, the training-reward sums, the periodic
    deterministic evaluations (learning curve, best actor, convergence) and the outcome.

    The best actor is the one with the smallest worst-case final distance and no crash,
    trained under the full curriculum (later ones win ties); the run has converged after
    ``cfg.patience`` such evaluations in a row within ``cfg.stop_tol_m``.
    """

    def __init__(self, env: LowLevelEnvConfig, cfg: LowLevelTrainConfig, seed: int,
                 batch: LowLevelBatch, t0: float, fly: EvalRollout | None = None) -> None:
        self.env, self.cfg, self.seed, self.batch, self.t0 = env, cfg, seed, batch, t0
        self._fly = fly
        """The evaluation flights (None: the env's nominal CF2X, :func:`rollout`)."""
        self.prof = {"env_s": 0.0, "update_s": 0.0, "eval_s": 0.0}
        self.starts = training_eval_starts(env, cfg.eval_random_starts, seed)
        self.curve: list[CurveRow] = []
        self.best: tuple[float, int, Mlp, list[EpisodeResult]] | None = None
        self.streak = 0
        self.converged_at: int | None = None
        self._sums = {"report": 0.0, "shaped": 0.0, "n": 0, "crashes": 0}

    def flights(self) -> EvalRollout:
        """What the periodic evaluations fly (looked up at each call)."""
        return self._fly or rollout

    def schedule(self, steps_done: int) -> float:
        """Set the batch's curriculum and start-box scale for ``steps_done``; the fraction of
        the curriculum done (0–1)."""
        cfg = self.cfg
        frac = min(1.0, steps_done / cfg.curriculum_steps)
        self.batch.curriculum = cfg.curriculum_start + (1.0 - cfg.curriculum_start) * frac
        self.batch.start_scale = cfg.start_scale_start + (1.0 - cfg.start_scale_start) * frac
        return frac

    def count(self, shaped: np.ndarray, term: np.ndarray, info: dict[str, Any]) -> None:
        """Add one batched training step: its shaped rewards, crashes and report rewards."""
        self._sums["report"] += float(info["report_reward"].sum())
        self._sums["shaped"] += float(shaped.sum())
        self._sums["n"] += len(shaped)
        self._sums["crashes"] += int(term.sum())

    def evaluate(self, actor: Any, steps_done: int) -> CurveRow:
        """Evaluate the actor now (a learning-curve row; the training sums start again)."""
        te = time.perf_counter()
        cfg, batch = self.cfg, self.batch
        net = actor_to_mlp(actor)
        res = self.flights()(lambda o: np.clip(net(o), -1, 1), self.env, self.starts, cfg.eval_steps,
                       cfg.goal_tol_m, settle_steps=100)
        finals = np.array([r.final_distance_m for r in res])
        n = self._sums["n"]
        row = CurveRow(steps_done, time.perf_counter() - self.t0,
                       self._sums["report"] / n if n else float("nan"),
                       self._sums["shaped"] / n if n else float("nan"), batch.curriculum,
                       float(finals.max()), float(finals.mean()),
                       float(np.mean([r.reward_per_step for r in res])))
        row.eval_finals_m = [round(r.final_distance_m, 3) if not r.crashed else -1.0 for r in res]
        row.train_crashes = int(self._sums["crashes"])
        self._sums.update(report=0.0, shaped=0.0, n=0, crashes=0)
        self.curve.append(row)
        score = float("inf") if any(r.crashed for r in res) else float(finals.max())
        # only a network trained under the full curriculum counts as a result
        full = batch.curriculum >= 1.0
        if full and (self.best is None or score <= self.best[0]):
            self.best = (score, steps_done, net, res)
        self.streak = self.streak + 1 if (full and score < cfg.stop_tol_m) else 0
        if self.streak >= cfg.patience and self.converged_at is None:
            self.converged_at = steps_done
        self.prof["eval_s"] += time.perf_counter() - te
        return row

    def outcome(self, actor: Any, steps_done: int, cpu0: float | None = None) -> LowLevelOutcome:
        """The finished run (evaluated at its last step): its best actor, or the last one if
        none was trained under the full curriculum.  With ``cpu0`` (``time.process_time()`` at
        the start) the profile also has the run's CPU time, ``cpu_s``."""
        if not self.curve or self.curve[-1].timesteps != steps_done:
            self.evaluate(actor, steps_done)
        wall_s = time.perf_counter() - self.t0
        if cpu0 is not None:
            self.prof["cpu_s"] = time.process_time() - cpu0
        if self.best is None:  # never reached the full curriculum: keep the last network
            net = actor_to_mlp(actor)
            self.best = (float("inf"), steps_done, net, self.flights()(
                lambda o: np.clip(net(o), -1, 1), self.env, self.starts, self.cfg.eval_steps,
                self.cfg.goal_tol_m))
        _, best_at, net, res = self.best
        return LowLevelOutcome(net=net, env=self.env, train=self.cfg, seed=self.seed, timesteps=steps_done,
                               wall_s=wall_s, converged=self.converged_at is not None,
                               converged_at=self.converged_at, best_at=best_at, curve=self.curve,
                               eval_starts=self.starts, last_eval=res, hover_pwm=self.batch.hover_pwm,
                               profile_s=self.prof)


def train_td3(env: LowLevelEnvConfig, cfg: LowLevelTrainConfig, seed: int = 0,
              progress: Progress | None = None, sim: Simulation | None = None) -> LowLevelOutcome:
    """TD3 until converged, out of timesteps or out of wall time."""
    import copy

    import torch

    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(seed)
    t0 = time.perf_counter()
    n = cfg.n_envs
    batch = sim.batch(n, seed) if sim else LowLevelBatch(env, n=n, seed=seed)
    run = TrainingRun(env, cfg, seed, batch, t0, sim.rollout if sim else None)
    prof = run.prof
    od, pd, ad = env.obs_dim, env.privileged_dim, env.act_dim
    actor, critic = _build(od, pd, tuple(cfg.hidden), ad)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    for p in (*actor_t.parameters(), *critic_t.parameters()):
        p.requires_grad_(False)
    opt_a = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)

    size = cfg.buffer_size
    b_obs = torch.zeros(size, od)
    b_priv = torch.zeros(size, pd)
    b_act = torch.zeros(size, ad)
    b_rew = torch.zeros(size)
    b_nobs = torch.zeros(size, od)
    b_npriv = torch.zeros(size, pd)
    b_done = torch.zeros(size)
    ptr, full = 0, False

    updates = 0
    gen = np.random.default_rng(seed + 1)
    obs, priv = batch.observe(), batch.privileged()
    steps_done, next_eval = 0, cfg.eval_every

    while steps_done < cfg.timesteps and time.perf_counter() - t0 < cfg.max_wall_s:
        frac = run.schedule(steps_done)
        sigma = cfg.noise_std + (cfg.final_noise_std - cfg.noise_std) * frac
        te = time.perf_counter()
        if steps_done < cfg.learning_starts:
            act = gen.uniform(-1.0, 1.0, size=(n, ad)) * 0.5
        else:
            with torch.no_grad():
                act = actor(torch.from_numpy(obs)).numpy()
            act = np.clip(act + gen.normal(scale=sigma, size=act.shape), -1.0, 1.0)
        nobs, rew, term, trunc, info = batch.step(act)
        npriv = batch.privileged()
        idx = (np.arange(n) + ptr) % size
        ti = torch.from_numpy(idx)
        b_obs[ti] = torch.from_numpy(obs)
        b_priv[ti] = torch.from_numpy(priv)
        b_act[ti] = torch.from_numpy(act.astype(np.float32))
        b_rew[ti] = torch.from_numpy(rew)
        b_nobs[ti] = torch.from_numpy(nobs)
        b_npriv[ti] = torch.from_numpy(npriv)
        b_done[ti] = torch.from_numpy(term.astype(np.float32))
        full = full or ptr + n >= size
        ptr = (ptr + n) % size
        run.count(rew, term, info)
        done = term | trunc
        if done.any():
            batch.reset(done)
            nobs, npriv = batch.observe(), batch.privileged()
        obs, priv = nobs, npriv
        steps_done += n
        prof["env_s"] += time.perf_counter() - te

        if steps_done >= cfg.learning_starts:
            te = time.perf_counter()
            high = size if full else ptr
            for _ in range(cfg.gradient_steps):
                j = torch.randint(0, high, (cfg.batch_size,))
                o, pv, a, r = b_obs[j], b_priv[j], b_act[j], b_rew[j]
                no, npv, d = b_nobs[j], b_npriv[j], b_done[j]
                with torch.no_grad():
                    eps = (torch.randn_like(a) * cfg.target_noise).clamp(-cfg.target_noise_clip,
                                                                         cfg.target_noise_clip)
                    na = (actor_t(no) + eps).clamp(-1.0, 1.0)
                    q_next = critic_t(torch.cat([no, npv, na], 1)).min(0).values
                    y = r + cfg.gamma * (1.0 - d) * q_next
                q = critic(torch.cat([o, pv, a], 1))
                loss_c = ((q - y) ** 2).mean()
                opt_c.zero_grad(set_to_none=True)
                loss_c.backward()
                opt_c.step()
                updates += 1
                if updates % cfg.policy_delay == 0:
                    loss_a = -critic(torch.cat([o, pv, actor(o)], 1))[0].mean()
                    opt_a.zero_grad(set_to_none=True)
                    loss_a.backward()
                    opt_a.step()
                    with torch.no_grad():
                        for net_, tgt in ((actor, actor_t), (critic, critic_t)):
                            for p, pt in zip(net_.parameters(), tgt.parameters(), strict=True):
                                pt.lerp_(p, cfg.tau)
            prof["update_s"] += time.perf_counter() - te

        if steps_done >= next_eval:
            next_eval += cfg.eval_every
            c = run.evaluate(actor, steps_done)
            if progress is not None:
                progress(steps_done, cfg.timesteps, {"eval_final_distance_max_m": c.eval_final_distance_max_m,
                                                     "curriculum": c.curriculum, "wall_s": c.wall_s})
            if run.converged_at is not None:
                break
    return run.outcome(actor, steps_done)
