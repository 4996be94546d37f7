"""The hover env: checkers for every approach, the report's reward, batched = independent."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from cfrl.errors import ConfigError
from cfrl.rl.hover.batch import HoverBatch
from cfrl.rl.hover.config import APPROACHES, ForceStep, HoverEnvConfig
from cfrl.rl.hover.env import HoverEnv
from cfrl.rl.hover.vec_env import HoverVecEnv

# Short closed-loop steps keep the checkers quick; the semantics are the same.
QUICK = {"step_timeout_s": 0.2}


@pytest.mark.parametrize("approach", APPROACHES)
def test_checkers_pass(approach: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(HoverEnv(approach=approach, **QUICK), skip_render_check=True)
        sb3_check_env(HoverEnv(approach=approach, **QUICK), warn=True)
    assert [str(w.message) for w in caught] == []


def test_observation_layout_at_start() -> None:
    env = HoverEnv(start=(0.5, -0.25, 1.0))
    obs, info = env.reset(seed=1)
    assert obs.shape == (12,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:3], [0.5, -0.25, 1.0])
    np.testing.assert_allclose(obs[3:], 0.0, atol=1e-7)
    # on the floor: the report's origin start rests on the collision box
    obs, _ = HoverEnv().reset(seed=1)
    np.testing.assert_allclose(obs[:3], [0.0, 0.0, 0.01])
    # a reset option overrides the start (the unseen [3, 3, 3] of the report)
    obs, info = env.reset(seed=2, options={"start": (3.0, 3.0, 3.0)})
    np.testing.assert_allclose(obs[:3], [3.0, 3.0, 3.0])
    np.testing.assert_allclose(info["start"], [3.0, 3.0, 3.0])


def test_closed_loop_reward_is_the_reports_equation_and_step_arrives() -> None:
    env = HoverEnv(start=(0.0, 0.0, 1.0), target=(0.3, 0.0, 1.2))
    obs, _ = env.reset(seed=0)
    a = np.array([1.0, -0.5, 0.25], dtype=np.float32)
    nxt, r, term, trunc, info = env.step(a)
    aim = obs[:3] + 0.05 * a
    assert r == pytest.approx(-np.sum((aim - np.array([0.3, 0.0, 1.2])) ** 2), rel=1e-5)
    assert info["arrived"] and not term and not trunc
    assert np.linalg.norm(nxt[:3] - aim) < env.config.reach_tol_m
    # arrival is checked at the 50 Hz control rate
    assert info["step_s"] == pytest.approx(round(info["step_s"] / 0.02) * 0.02)
    assert 0.02 <= info["step_s"] <= env.config.step_timeout_s


def test_batched_closed_loop_equals_independent_envs() -> None:
    """Drones that arrive early are frozen, so a batch is N independent episodes."""
    cfg = HoverEnvConfig(start=(0.0, 0.0, 1.0))
    acts = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.1], [-1.0, 1.0, 1.0]])
    batch = HoverBatch(cfg, n=3, seed=0)
    for _ in range(2):
        obs_b, r_b, _, _, info_b = batch.step(acts)
    for i in range(3):
        single = HoverBatch(cfg, n=1, seed=0)
        for _ in range(2):
            obs_s, r_s, _, _, info_s = single.step(acts[i:i + 1])
        np.testing.assert_allclose(obs_b[i], obs_s[0], atol=1e-6)
        assert r_b[i] == pytest.approx(r_s[0])
        assert batch.time_s[i] == pytest.approx(single.time_s[0])
    assert len(set(np.round(batch.time_s, 6))) > 1  # the three took different times


def test_open_loop_runs_one_period_and_discrete_moves_by_primitives() -> None:
    ol = HoverEnv(approach="open-loop", start=(0.0, 0.0, 1.0))
    ol.reset(seed=0)
    *_, info = ol.step(np.array([1.0, 0.0, 0.0], dtype=np.float32))
    assert info["step_s"] == pytest.approx(0.02)
    d = HoverEnv(approach="discrete", start=(0.0, 0.0, 1.0))
    obs, _ = d.reset(seed=0)
    nxt, r, _, _, info = d.step(5)  # +z
    aim = obs[:3] + [0.0, 0.0, 0.05]
    assert r == pytest.approx(-np.sum((aim - [0.0, 0.0, 1.0]) ** 2), rel=1e-5)
    assert info["arrived"] and np.linalg.norm(nxt[:3] - aim) < d.config.reach_tol_m


def test_pure_rl_tumble_terminates_with_the_crash_penalty() -> None:
    env = HoverEnv(approach="pure-rl", start=(0.0, 0.0, 1.0))
    env.reset(seed=0)
    steps = 0
    term = trunc = False
    while not (term or trunc) and steps < 100:
        _, r, term, trunc, _ = env.step(np.array([1.0, -1.0, -1.0, 1.0], dtype=np.float32))
        steps += 1
    assert term and not trunc and steps < 50
    assert r < -env.config.crash_penalty + 0.0


def test_disturbance_pushes_through_external_force() -> None:
    """A 0.027 N push on a 0.027 kg drone holding hover thrust: 1 m/s² along x."""
    push = (ForceStep(start_s=0.0, duration_s=0.1, force_n=(0.027, 0.0, 0.0)),)
    env = HoverEnv(approach="pure-rl", start=(0.0, 0.0, 1.0), disturbance=push)
    env.reset(seed=0)
    zero = np.zeros(4, dtype=np.float32)
    for _ in range(5):  # 0.1 s
        obs, *_ = env.step(zero)
    assert obs[6] == pytest.approx(0.1, rel=0.05)
    for _ in range(5):  # the push is over: velocity holds
        obs, *_ = env.step(zero)
    assert obs[6] == pytest.approx(0.1, rel=0.05)


def test_vec_env_resets_finished_episodes_as_sb3_expects() -> None:
    venv = HoverVecEnv(HoverEnvConfig(approach="pure-rl", start=(0.0, 0.0, 1.0), max_steps=2), n=3, seed=0,
                       stagger=False)
    venv.reset()
    venv.step(np.zeros((3, 4)))
    obs, rew, done, infos = venv.step(np.full((3, 4), 0.5))
    assert done.all() and rew.dtype == np.float32
    for i in range(3):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"][2] > 1.0  # the push up happened before the reset
        np.testing.assert_allclose(obs[i, :3], [0.0, 0.0, 1.0])
        assert infos[i]["episode"]["l"] == 2
    assert len(venv.completed) == 3


def test_random_starts_come_from_the_box() -> None:
    cfg = HoverEnvConfig(start_low=(-1.0, -1.0, 0.5), start_high=(1.0, 1.0, 2.0), random_start_prob=1.0)
    b = HoverBatch(cfg, n=200, seed=3)
    assert (b.start >= [-1.0, -1.0, 0.5]).all() and (b.start <= [1.0, 1.0, 2.0]).all()
    assert b.start[:, 0].std() > 0.4


@pytest.mark.parametrize("change", [
    {"approach": "hover"}, {"control_hz": 60.0}, {"action_scale": 0.0}, {"target": (0.0, 1.0)},
    {"start_low": (0.0, 0.0, 0.0)}, {"max_steps": 0},
    {"disturbance": (ForceStep(0.0, -1.0, (1.0, 0.0, 0.0)),)},
])
def test_bad_config_is_refused(change: dict) -> None:
    with pytest.raises(ConfigError):
        HoverEnvConfig().replace(**change)


def test_config_round_trips_through_a_manifest_dict() -> None:
    cfg = HoverEnvConfig(approach="discrete", start_low=(-1.0, -1.0, 0.0), start_high=(1.0, 1.0, 2.0),
                         disturbance=(ForceStep(1.0, 0.5, (0.01, 0.0, -0.01)),))
    assert HoverEnvConfig.from_dict(cfg.to_dict()) == cfg


def test_vec_env_staggers_the_first_episodes() -> None:
    venv = HoverVecEnv(HoverEnvConfig(approach="pure-rl", start=(0.0, 0.0, 1.0), max_steps=50), n=64, seed=0)
    venv.reset()
    ends = []
    for _ in range(50):
        _, _, done, _ = venv.step(np.zeros((64, 4)))
        ends.append(int(done.sum()))
    assert sum(ends) == 64 and max(ends) < 10  # every env finished once, not all together


@pytest.mark.parametrize("approach", ["closed-loop", "open-loop"])
def test_climb_below_drops_the_horizontal_move_of_a_drone_on_the_floor(approach: str) -> None:
    # the report's reward is −‖pos + Δ − target‖² with Δ the move executed: on the floor
    # (z 0.01 m, below 0.05 m) a move (+1, 0, +1) · 0.05 m executes as (0, 0, 0.05)
    on = HoverBatch(HoverEnvConfig(approach=approach, climb_below_m=0.05, **QUICK), n=1, seed=0)
    off = HoverBatch(HoverEnvConfig(approach=approach, **QUICK), n=1, seed=0)
    a = np.array([[1.0, 0.0, 1.0]])
    _, r_on, *_ = on.step(a)
    _, r_off, *_ = off.step(a)
    assert r_on[0] == pytest.approx(-(1.0 - 0.06) ** 2)
    assert r_off[0] == pytest.approx(-(0.05 ** 2 + (1.0 - 0.06) ** 2))
    # in the air the move is the report's, whatever the field
    air = HoverBatch(HoverEnvConfig(approach=approach, climb_below_m=0.05, start=(0.0, 0.0, 0.5), **QUICK),
                     n=1, seed=0)
    _, r_air, *_ = air.step(a)
    assert r_air[0] == pytest.approx(-(0.05 ** 2 + (1.0 - 0.55) ** 2))


def test_climb_below_is_written_only_when_set() -> None:
    # a manifest written before the field existed reads back as the config it was
    assert "climb_below_m" not in HoverEnvConfig().to_dict()
    cfg = HoverEnvConfig(climb_below_m=0.05)
    assert HoverEnvConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match="climb_below_m"):
        HoverEnvConfig(climb_below_m=-0.1)
