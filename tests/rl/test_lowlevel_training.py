"""What both low-level learners share (``rl.hover.td3_torch.TrainingRun``): curriculum, training
sums, evaluations (best actor, convergence), outcome; and a tiny run of each learner."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.rl.hover import td3_torch
from cfrl.rl.hover.eval import EpisodeResult
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig, LowLevelTrainConfig
from cfrl.rl.hover.lowlevel_env import LowLevelBatch
from cfrl.rl.hover.lowlevel_train import train_lowlevel
from cfrl.rl.hover.td3_torch import TrainingRun

TINY = dict(n_envs=32, timesteps=3072, eval_every=1024, eval_steps=40, eval_random_starts=1,
            learning_starts=512, batch_size=64, buffer_size=4096, curriculum_steps=2048,
            max_wall_s=600.0, rollout_steps=16, minibatches=2, epochs=2)


def _episode(final: float, crashed: bool = False) -> EpisodeResult:
    return EpisodeResult(start=(0.0, 0.0, 0.0), final_distance_m=final, time_to_reach_s=None,
                         reward_per_step=-final ** 2, steps=1, crashed=crashed,
                         t=np.zeros(1), pos=np.zeros((1, 3)))


def test_best_actor_and_convergence_rules(monkeypatch: pytest.MonkeyPatch) -> None:
    env = LowLevelEnvConfig(approach="rates")
    cfg = LowLevelTrainConfig(algo="td3", **{**TINY, "patience": 2, "goal_tol_m": 0.05, "stop_tol_m": 0.05})
    run = TrainingRun(env, cfg, 0, LowLevelBatch(env, n=4, seed=0), t0=0.0)
    actor = td3_torch._build(env.obs_dim, env.privileged_dim, (8,), env.act_dim)[0]
    evals = iter([[_episode(0.01), _episode(0.02)],          # partial curriculum: not a result
                  [_episode(0.03), _episode(0.04)],          # full: best so far, 1 in a row
                  [_episode(0.01), _episode(0.2, True)],     # a crash: worst score, streak ends
                  [_episode(0.04), _episode(0.02)],          # ties the best: later wins, 1 in a row
                  [_episode(0.01), _episode(0.045)]])        # worse than the best, 2 in a row: converged
    monkeypatch.setattr(td3_torch, "rollout", lambda *a, **k: next(evals))
    # the curriculum runs from curriculum_start to 1 over curriculum_steps
    assert run.schedule(0) == 0.0 and run.batch.curriculum == cfg.curriculum_start
    assert run.schedule(cfg.curriculum_steps // 2) == 0.5
    run.count(np.array([1.0, 3.0]), np.array([False, True]), {"report_reward": np.array([-0.5, -1.5])})
    row = run.evaluate(actor, 100)
    # means per transition since the last row; crashes counted; finals rounded to mm
    assert (row.train_shaped_reward_per_step, row.train_reward_per_step) == (2.0, -1.0)
    assert row.train_crashes == 1 and row.eval_finals_m == [0.01, 0.02] and run.best is None
    run.schedule(cfg.curriculum_steps)
    assert run.batch.curriculum == 1.0
    run.evaluate(actor, 200)
    assert np.isnan(run.curve[-1].train_reward_per_step)  # no training step since the last row
    assert run.best is not None and run.best[1] == 200 and run.streak == 1
    run.evaluate(actor, 300)
    assert run.best[1] == 200 and run.streak == 0 and run.curve[-1].eval_finals_m[1] == -1.0
    run.evaluate(actor, 400)
    assert run.best[1] == 400 and run.streak == 1 and run.converged_at is None
    run.evaluate(actor, 500)
    assert run.converged_at == 500
    out = run.outcome(actor, 500)
    assert out.best_at == 400 and out.converged and len(out.curve) == 5


def test_the_stop_rule_holds_a_margin_below_the_goal(monkeypatch: pytest.MonkeyPatch) -> None:
    env = LowLevelEnvConfig(approach="rates")
    cfg = LowLevelTrainConfig(algo="td3", **{**TINY, "patience": 1, "stop_tol_m": 0.04})
    run = TrainingRun(env, cfg, 0, LowLevelBatch(env, n=4, seed=0), t0=0.0)
    actor = td3_torch._build(env.obs_dim, env.privileged_dim, (8,), env.act_dim)[0]
    evals = iter([[_episode(0.01), _episode(0.045)], [_episode(0.01), _episode(0.039)]])
    monkeypatch.setattr(td3_torch, "rollout", lambda *a, **k: next(evals))
    run.schedule(cfg.curriculum_steps)
    run.evaluate(actor, 100)  # inside the 5 cm goal, outside the 4 cm stop bar: go on
    assert run.converged_at is None and run.best is not None
    run.evaluate(actor, 200)
    assert run.converged_at == 200


@pytest.mark.timeout(300)
@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_a_tiny_run_of_each_learner(algo: str) -> None:
    cfg = LowLevelTrainConfig(algo=algo, **TINY)
    out = train_lowlevel(LowLevelEnvConfig(approach="rates"), cfg, seed=3)
    # an evaluation every eval_every transitions and none repeated at the end
    assert [r.timesteps for r in out.curve] == [1024, 2048, 3072] and out.timesteps == 3072
    assert out.curve[-1].curriculum == 1.0 and out.best_at == 3072
    assert all(len(r.eval_finals_m) == 2 for r in out.curve)  # the preset start + 1 draw
    assert out.net.in_dim == out.env.obs_dim and out.net.out_dim == 4
    assert {"env_s", "update_s", "eval_s"} <= set(out.profile_s)


@pytest.mark.parametrize(("make", "message"), [
    (lambda: LowLevelEnvConfig(approach="wings"), "unknown low-level approach"),
    (lambda: LowLevelEnvConfig(control_hz=70.0), "control_hz must divide"),
    (lambda: LowLevelEnvConfig().replace(history=0), "history and max_steps"),
    (lambda: LowLevelTrainConfig(algo="sac"), "unknown low-level algorithm"),
    (lambda: LowLevelTrainConfig().replace(hidden=()), "hidden needs"),
])
def test_lowlevel_configs_are_checked_on_construction(make, message: str) -> None:
    # however they are made (directly, a copy with changes, a manifest), as every config is
    from cfrl.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        make()



def test_the_symmetry_loss_pulls_an_actor_to_the_airframes_mirror_symmetry() -> None:
    import torch

    from cfrl.rl.hover import ppo_torch
    from cfrl.rl.hover.lowlevel_symmetry import action_mirror, observation_mirror

    torch.set_num_threads(1)
    for approach in ("pure-rl", "rates"):
        env = LowLevelEnvConfig(approach=approach)
        torch.manual_seed(0)
        actor = ppo_torch._mlp(env.obs_dim, (32, 32), env.act_dim, squash=True)
        torch.nn.init.normal_(actor[-2].weight, std=0.3)  # an actor far from symmetric
        obs = torch.from_numpy(LowLevelBatch(env, n=256, seed=11).observe())
        mirrors = ppo_torch._mirrors(env)

        def gap(actor=actor, obs=obs, env=env) -> float:
            with torch.no_grad():
                a = actor(obs).numpy()
                return float(np.mean([np.sum((actor(torch.from_numpy(observation_mirror(env, m)(
                    obs.numpy()))).numpy() - action_mirror(env, m)(a)) ** 2, axis=1).mean()
                    for m in ("x", "y")]))

        before = gap()
        # the loss is the gap the maps measure, computed independently here
        with torch.no_grad():
            assert float(ppo_torch.symmetry_loss(actor, obs, actor(obs), mirrors)) == pytest.approx(
                2 * before, rel=1e-4)
        opt = torch.optim.Adam(actor.parameters(), lr=3e-3)
        for _ in range(200):
            loss = ppo_torch.symmetry_loss(actor, obs, actor(obs), mirrors)
            opt.zero_grad()
            loss.backward()
            opt.step()
        assert gap() < 0.05 * before, (approach, before, gap())
