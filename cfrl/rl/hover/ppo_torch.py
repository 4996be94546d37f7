"""PPO written directly in torch for the low-level hover task, on many batched episodes.

Why on-policy here, against the off-policy TD3 of "Learning to Fly in Seconds": what makes
their training fast is a C++ learner whose gradient step costs microseconds, so one step per
transition is affordable.  In torch on a CPU a small-network gradient step costs ~2 ms of
fixed overhead (measured here: batch 256 and batch 1024 cost about the same), while the
batched numpy physics makes a transition cost ~1 µs.  So transitions are cheap and gradient
steps dear — the opposite trade — and the learner that turns the most transitions into the
fewest, largest gradient steps wins: PPO over 1024 episodes, a few large minibatches per
iteration.  The rest of their recipe is kept (action history, rotation matrix, asymmetric
critic, reward curriculum, randomisation, normalised observations; see
:mod:`cfrl.rl.hover.lowlevel_config`).

The actor's mean is tanh-squashed and is what is shipped and flown (deterministic); the
exploration noise is a learned state-independent standard deviation on it.  The critic sees
the privileged state too and predicts the return times (1 − γ).  Truncated episodes bootstrap
from the value of their last observation; crashes do not.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig, LowLevelTrainConfig
from cfrl.rl.hover.lowlevel_env import LowLevelBatch
from cfrl.rl.hover.td3_torch import LowLevelOutcome, Progress, Simulation, TrainingRun


def _mlp(d_in: int, hidden: tuple[int, ...], d_out: int, squash: bool) -> Any:
    import torch.nn as nn

    layers: list[Any] = []
    d = d_in
    for w in hidden:
        layers += [nn.Linear(d, w), nn.ReLU()]
        d = w
    last = nn.Linear(d, d_out)
    nn.init.uniform_(last.weight, -1e-3, 1e-3)  # start near the hover command
    nn.init.zeros_(last.bias)
    layers.append(last)
    if squash:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def symmetry_loss(actor: Any, obs: Any, mean: Any, mirrors: list[tuple[Any, Any, Any, Any]]) -> Any:
    """Σ over the mirrors of the mean squared distance between the actor's action at the
    mirrored observations and the mirror image of its action ``mean`` at ``obs``."""
    return sum(((actor(obs[:, oi] * osg) - mean[:, ai] * asg) ** 2).sum(-1).mean()
               for oi, osg, ai, asg in mirrors)


def _mirrors(env: LowLevelEnvConfig) -> list[tuple[Any, Any, Any, Any]]:
    """Both mirror maps of the observation and the action, as torch index and sign tensors."""
    import torch

    from cfrl.rl.hover.lowlevel_symmetry import action_mirror, observation_mirror

    out = []
    for m in ("x", "y"):
        om, am = observation_mirror(env, m), action_mirror(env, m)
        out.append((torch.from_numpy(om.index), torch.from_numpy(om.sign),
                    torch.from_numpy(am.index), torch.from_numpy(am.sign)))
    return out


def train_ppo(env: LowLevelEnvConfig, cfg: LowLevelTrainConfig, seed: int = 0,
              progress: Progress | None = None, sim: Simulation | None = None) -> LowLevelOutcome:
    """Train until converged, out of timesteps or out of wall time."""
    import torch

    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(seed)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    n, T = cfg.n_envs, cfg.rollout_steps
    batch = sim.batch(n, seed) if sim else LowLevelBatch(env, n=n, seed=seed)
    run = TrainingRun(env, cfg, seed, batch, t0, sim.rollout if sim else None)
    prof = run.prof
    od, pd, ad = env.obs_dim, env.privileged_dim, env.act_dim
    actor = _mlp(od, tuple(cfg.hidden), ad, squash=True)
    critic = _mlp(od + pd, tuple(cfg.hidden), 1, squash=False)
    log_std = torch.nn.Parameter(torch.full((ad,), math.log(cfg.noise_std)))
    # fused: one kernel for all of a network's tensors (3x less CPU per step than foreach,
    # measured on this host; the step is dominated by per-op overhead at these sizes)
    opt_a = torch.optim.Adam([*actor.parameters(), log_std], lr=cfg.actor_lr, fused=True)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, fused=True)
    gamma, lam, vscale = cfg.gamma, cfg.gae_lambda, 1.0 - cfg.gamma

    steps_done, next_eval = 0, cfg.eval_every
    obs, priv = batch.observe(), batch.privileged()
    mirrors = _mirrors(env) if cfg.symmetry_weight > 0 else []

    b_obs = torch.zeros(T, n, od)
    b_priv = torch.zeros(T, n, pd)
    b_act = torch.zeros(T, n, ad)
    b_logp = torch.zeros(T, n)
    b_rew = torch.zeros(T, n)
    b_done = torch.zeros(T, n)
    b_val = torch.zeros(T + 1, n)
    while steps_done < cfg.timesteps and time.perf_counter() - t0 < cfg.max_wall_s:
        run.schedule(steps_done)
        te = time.perf_counter()
        with torch.no_grad():
            std = log_std.exp()
            for t in range(T):
                o = torch.from_numpy(obs)
                pv = torch.from_numpy(priv)
                mean = actor(o)
                a = mean + std * torch.randn_like(mean)
                b_logp[t] = (-0.5 * ((a - mean) / std) ** 2 - log_std).sum(-1)
                b_obs[t], b_priv[t], b_act[t] = o, pv, a
                b_val[t] = critic(torch.cat([o, pv], 1)).squeeze(-1) / vscale
                nobs, rew, term, trunc, info = batch.step(a.numpy())
                r = torch.from_numpy(rew.astype(np.float32))
                if trunc.any():
                    # a time limit is not an end: bootstrap from the last observation
                    rows = torch.from_numpy(trunc)
                    last = torch.cat([torch.from_numpy(nobs), torch.from_numpy(batch.privileged())], 1)
                    r[rows] += gamma * critic(last[rows]).squeeze(-1) / vscale
                b_rew[t] = r
                done = term | trunc
                b_done[t] = torch.from_numpy(done.astype(np.float32))
                run.count(rew, term, info)
                if done.any():
                    batch.reset(done)
                    nobs = batch.observe()
                obs, priv = nobs, batch.privileged()
            last_in = torch.cat([torch.from_numpy(obs), torch.from_numpy(priv)], 1)
            b_val[T] = critic(last_in).squeeze(-1) / vscale
            adv = torch.zeros(T, n)
            gae = torch.zeros(n)
            for t in reversed(range(T)):
                nonterm = 1.0 - b_done[t]
                delta = b_rew[t] + gamma * b_val[t + 1] * nonterm - b_val[t]
                gae = delta + gamma * lam * nonterm * gae
                adv[t] = gae
            ret = adv + b_val[:T]
        steps_done += n * T
        prof["env_s"] += time.perf_counter() - te

        te = time.perf_counter()
        fo, fp, fa = b_obs.reshape(-1, od), b_priv.reshape(-1, pd), b_act.reshape(-1, ad)
        flp, fadv, fret = b_logp.reshape(-1), adv.reshape(-1), ret.reshape(-1) * vscale
        fadv = (fadv - fadv.mean()) / (fadv.std() + 1e-8)
        total = fo.shape[0]
        mb = max(1, total // cfg.minibatches)
        for _ in range(cfg.epochs):
            perm = torch.randperm(total)
            for k in range(cfg.minibatches):
                j = perm[k * mb:(k + 1) * mb]
                mean = actor(fo[j])
                lp = (-0.5 * ((fa[j] - mean) / log_std.exp()) ** 2 - log_std).sum(-1)
                ratio = torch.exp(lp - flp[j])
                loss_a = -torch.min(ratio * fadv[j],
                                    ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * fadv[j]).mean()
                if mirrors:
                    loss_a = loss_a + cfg.symmetry_weight * symmetry_loss(actor, fo[j], mean, mirrors)
                opt_a.zero_grad(set_to_none=True)
                loss_a.backward()
                opt_a.step()
                v = critic(torch.cat([fo[j], fp[j]], 1)).squeeze(-1)
                loss_c = ((v - fret[j]) ** 2).mean()
                opt_c.zero_grad(set_to_none=True)
                loss_c.backward()
                opt_c.step()
        with torch.no_grad():
            # the exploration noise follows the curriculum down to its floor
            log_std.clamp_(min=math.log(cfg.final_noise_std))
        prof["update_s"] += time.perf_counter() - te

        if steps_done >= next_eval:
            next_eval += cfg.eval_every
            c = run.evaluate(actor, steps_done)
            if progress is not None:
                progress(steps_done, cfg.timesteps, {"eval_final_distance_max_m": c.eval_final_distance_max_m,
                                                     "curriculum": c.curriculum, "wall_s": c.wall_s,
                                                     "cpu_s": round(time.process_time() - cpu0, 1),
                                                     "noise_std": float(log_std.detach().exp().mean()),
                                                     "finals_m": c.eval_finals_m,
                                                     "train_shaped": round(c.train_shaped_reward_per_step, 3),
                                                     "train_crashes": c.train_crashes})
            if run.converged_at is not None:
                break
    return run.outcome(actor, steps_done, cpu0)
