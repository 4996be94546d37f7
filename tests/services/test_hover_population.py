"""Hover policies trained and judged on a population around a calibrated model
(``cfrl train hover --model NAME --randomize``, ``cfrl eval hover --model NAME --randomize``).

Expectations from outside the code under test: the gain-set checks' own loop
(:func:`cfrl.sim.population.run`) for the effects, the plain hover evaluation
(:func:`cfrl.rl.hover.eval.rollout`, what ``cfrl eval hover`` flies) for a population of one,
one drone flown alone for a batch of several, the shipped model file's own sha256, and the
Mellinger's z loop for a heavier airframe.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from training_kit import assert_written_and_judged

from cfrl.cli.main import run
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.setpoint import Setpoint
from cfrl.model import DEFAULT_MODEL
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.policy import load_policy
from cfrl.rl.hover.population_batch import EffectsLoop, PopulationVecEnv, population_rollout
from cfrl.services.hover import eval_hover_job, train_hover_job
from cfrl.services.hover_population import eval_hover_population_job
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.models import load_named
from cfrl.sim.population import Population, Spread, redraw_members, sample
from cfrl.sim.population import run as population_run
from cfrl.sim.state import hover_state

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"
MODEL = "nanobench-cf21-id"
# As tests/services/test_hover.py: a hundred transitions, one evaluation, short episodes
TINY = {"n_envs": 16, "learning_starts": 32, "gradient_steps": 2, "first_eval": None, "eval_every": 128,
        "eval_steps": 4, "eval_random_starts": 1, "final_eval_steps": 4,
        "env": {"step_timeout_s": 0.1, "max_steps": 3}}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """A tiny closed-loop run on the shipped calibrated model, a fresh member per episode;
    the manifest's population: 3 members."""
    root = tmp_path_factory.mktemp("policies")
    s = train_hover_job(approach="closed-loop", config="fast", timesteps=128, seed=4, root=root,
                        overrides=TINY, model=MODEL, randomize=True, members=3)
    return root, s


def test_the_manifest_records_the_model_and_its_population(trained: tuple[Path, dict]) -> None:
    root, s = trained
    m = json.loads((root / "hover" / "v1" / "manifest.json").read_text())
    shipped = json.loads((REPO_POLICIES / "models" / f"{MODEL}.json").read_text())
    sm = m["sim_model"]
    # the model's identity as its own file states it
    assert sm["name"] == MODEL and sm["sha256"] == shipped["model_sha256"]
    assert sm["effects_sha256"] == shipped["effects_sha256"] and sm["randomize"] is True
    assert sm["spread"] == dataclasses.asdict(Spread())
    pe = m["population_evaluation"]
    assert pe["model"] == MODEL and pe["model_sha256"] == shipped["model_sha256"]
    assert pe["members"] == 3 and pe["randomized"] is True and pe["steps"] == TINY["final_eval_steps"]
    assert [r["start"] for r in pe["results"]] == [[0.0, 0.0, 0.0], [3.0, 3.0, 3.0]]
    for r in pe["results"]:
        finals = np.array(r["members_final_distance_m"])
        assert len(finals) == 3 and r["nominal"]["final_distance_m"] == finals[0]
        unstable = finals > pe["unstable_above_m"]
        assert r["unstable_fraction"] == pytest.approx(unstable.mean(), abs=1e-12)
        if (~unstable).any():
            assert r["final_distance_m"]["median"] == pytest.approx(np.median(finals[~unstable]), abs=1e-12)
            assert r["final_distance_m"]["worst10"] == pytest.approx(np.percentile(finals[~unstable], 90),
                                                                   abs=1e-12)
    assert "--model nanobench-cf21-id --randomize --members 3" in m["reproduce"]
    assert s["population_evaluation"] == pe and s["sim_model"] == sm


def test_eval_hover_model_reproduces_the_manifest(trained: tuple[Path, dict], monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture) -> None:
    """A fresh ``cfrl eval hover --model … --randomize`` of the version (same members, the
    recorded population seed 0) flies the same numbers (the network loaded from its
    safetensors, as ``cfrl hover`` loads it, not the one training held)."""
    root, _ = trained
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    capsys.readouterr()
    assert run(["eval", "hover", "--policy", "v1", "--model", MODEL, "--randomize", "--members", "3",
                "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    recorded = json.loads((root / "hover" / "v1" / "manifest.json").read_text())["population_evaluation"]
    got = out["population"]
    assert out["trained_on"]["name"] == MODEL
    for r_got, r_rec in zip(got["results"], recorded["results"], strict=True):
        np.testing.assert_allclose(r_got["members_final_distance_m"], r_rec["members_final_distance_m"],
                                   rtol=0, atol=1e-9)
        assert r_got["unstable_fraction"] == r_rec["unstable_fraction"]
        assert r_got["nominal"]["mean_distance_10s_m"] == pytest.approx(
            r_rec["nominal"]["mean_distance_10s_m"], abs=1e-9)
    # the rich table names the model and the distribution's columns
    assert run(["eval", "hover", "--policy", "v1", "--model", MODEL, "--randomize", "--members", "3"]) == 0
    text = capsys.readouterr().out
    assert MODEL in text and "worst 10 %" in text and "unstable" in text


def test_the_train_command_trains_on_the_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture) -> None:
    """``cfrl train hover --model … --randomize`` end to end through the CLI (the fast
    preset cut to TINY): the version, its population table, its manifest's model."""
    import cfrl.services.hover as hover_service
    from cfrl.rl.hover.train_config import preset

    def tiny(config: str, approach: str, timesteps: int | None = None) -> tuple:
        env, cfg = preset(config, approach, timesteps)
        changes = dict(TINY)
        return env.replace(**changes.pop("env")), cfg.replace(**changes)

    monkeypatch.setattr(hover_service, "preset", tiny)
    monkeypatch.setenv("CFRL_POLICIES", str(tmp_path))
    capsys.readouterr()
    code = run(["train", "hover", "--model", MODEL, "--randomize", "--members", "2", "--timesteps", "128",
                "--seed", "1"])
    cap = capsys.readouterr()
    out = cap.out
    assert_written_and_judged(code, cap.err, tmp_path)
    assert "v1 closed-loop" in out and f"across the population around {MODEL}" in out
    assert "2 randomised members" in out
    m = json.loads((tmp_path / "hover" / "v1" / "manifest.json").read_text())
    assert m["sim_model"]["name"] == MODEL and m["population_evaluation"]["members"] == 2


def test_training_flies_a_fresh_member_every_episode() -> None:
    named = load_named(MODEL)
    cfg = HoverEnvConfig(max_steps=3, step_timeout_s=0.1)
    venv = PopulationVecEnv(cfg, 4, redraw_members(named, True, seed=1), seed=1)
    core = venv.core
    first = [m.mass for m in core.pop.models]
    # drones 0 and 2 start new episodes: they fly new members, 1 and 3 keep theirs
    core.reset(np.array([True, False, True, False]))
    again = [m.mass for m in core.pop.models]
    assert again[0] != first[0] and again[2] != first[2] and again[1::2] == first[1::2]
    assert [float(np.ravel(core.phys.params.mass)[i]) for i in range(4)] == again  # the physics flies them
    for m in again:  # the default spread: mass × (1 ± 5 %)
        assert abs(m / named.model.mass - 1.0) <= Spread().mass + 1e-12
    # without --randomize every episode flies the model itself
    same = PopulationVecEnv(cfg, 3, redraw_members(named, False, seed=1), seed=1).core
    same.reset(np.ones(3, dtype=bool))
    assert all(m == named.model for m in same.pop.models)
    assert all(e == named.effects for e in same.pop.effects)


def test_effects_fly_as_the_gain_checks_fly_them() -> None:
    """The hover batch's loop (battery model, firmware compensation, trim, drag) against
    :func:`cfrl.sim.population.run`, which flies the population for ``cfrl gains check``:
    two randomised members holding a hover setpoint for 1.5 s, identical trajectories."""
    named = load_named(MODEL)
    pop = sample(named.model, named.effects, 3, seed=5).take(np.array([1, 2]))
    assert pop.effects[0].drag_k > 0 and pop.effects[0].battery and pop.effects[0].compensation
    p0 = np.array([0.0, 0.0, 0.5])
    sp = Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3))
    loops = [ClosedLoop(2, "mellinger", [FIRMWARE_DEFAULTS] * 2, pop.models, ticks_per_step=1),
             EffectsLoop(2, FIRMWARE_DEFAULTS, pop.models, pop.effects, 1)]
    for loop in loops:
        st = hover_state(p0, pop.models[0], 2)
        st.rpm[:] = np.reshape(np.asarray(loop.physics.params.hover_rpm), (-1, 1))
        loop.set_state(st)
    ref = population_run(loops[0], 1500, lambda k: sp, pop.effects, pop.models).pos
    mine = []
    for _ in range(1500):
        mine.append(np.array(loops[1].state().pos))
        loops[1].step(sp)
    np.testing.assert_allclose(np.array(mine), ref, rtol=0, atol=1e-12)


def test_a_population_of_one_is_the_plain_evaluation() -> None:
    """One member, no randomisation, on the report's CF2X: what ``cfrl eval hover`` flies
    (the plain hover batch, its 2 ms step) to the last bit."""
    plain = eval_hover_job("v1", steps=25)
    pop = eval_hover_population_job("v1", "cf2x", randomize=False, members=1, steps=25)
    got = [r["members_final_distance_m"][0] for r in pop["population"]["results"]]
    want = [e["final_distance_m"] for e in plain["episodes"]]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("policy", ["v5", "v6"])
def test_a_low_level_population_of_one_is_the_plain_evaluation(policy: str) -> None:
    """The shipped rates (v5) and pure-rl (v6) policies: one copy of the CF2X without
    effects flies what ``cfrl eval hover`` flies on the low-level env, to the last bit."""
    plain = eval_hover_job(policy, steps=60)
    pop = eval_hover_population_job(policy, "cf2x", randomize=False, members=1, steps=60)
    got = [r["members_final_distance_m"][0] for r in pop["population"]["results"]]
    np.testing.assert_allclose(got, [e["final_distance_m"] for e in plain["episodes"]], rtol=0, atol=1e-12)


def test_a_batch_is_its_members_flown_alone() -> None:
    """Arrival freezing restores the effects' memory too: each member of a batch ends where
    it ends flown alone.  The CF2X's airframe (which reaches its setpoints: members arrive at
    different periods) with the calibrated model's battery, compensation and drag."""
    pol = load_policy("v1")
    env = pol.env.replace(reach_tol_m=0.04)  # members arrive after 0.1-1 s, each its own
    named = load_named(MODEL)
    pop = sample(DEFAULT_MODEL, named.effects, 3, seed=2)
    starts = np.array([[0.0, 0.0, 0.8], [0.3, -0.2, 1.2]])
    together = population_rollout(pol.act_batch, env, pop, starts, 12)
    for i in range(len(pop)):
        alone = population_rollout(pol.act_batch, env, pop.take(np.array([i])), starts, 12)
        for s in range(len(starts)):
            np.testing.assert_allclose(together[s * len(pop) + i].pos, alone[s].pos, rtol=0, atol=1e-9)


def test_a_heavier_member_sinks_faster() -> None:
    """The Mellinger's thrust feed-forward is the firmware's nominal mass × g; the rest is
    carried by the z error through kp_z and an integrator bounded by i_range_z, which on the
    calibrated model's weak thrust map cannot carry even the model itself (the gain checks'
    finding: members a few % weaker end on the floor).  v1 holds its hover point with
    setpoints at most 5 cm above the drone, so each 1 s step it sinks by the sag less 5 cm:
    more for a heavier airframe, less for a lighter one.  Ten steps from the hover point on
    the model, 5 % heavier and 5 % lighter (measured: 0.24, 0.01 and 0.55 m; the order is
    the physics, the sizes only make it far from a tie)."""
    pol = load_policy("v1")
    named = load_named(MODEL)
    ms = [named.model, named.model.replace(mass=named.model.mass * 1.05),
          named.model.replace(mass=named.model.mass * 0.95)]
    pop = Population(ms, [named.effects] * 3, 0, Spread())
    nominal, heavy, light = (r.pos[-1, 2] for r in population_rollout(
        pol.act_batch, pol.env, pop, np.array([pol.env.target]), 10))
    assert heavy < nominal < light < pol.env.target[2]


@pytest.fixture
def policies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "policies"
    shutil.copytree(REPO_POLICIES, root)
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    return root


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize(("argv", "words"), [
    (["train", "hover", "--model", "nope"], "unknown model 'nope'"),
    (["train", "hover", "--randomize"], "--randomize needs --model"),
    (["train", "hover", "--members", "5"], "--members needs --model"),
    (["eval", "hover", "--policy", "v1", "--members", "5"], "--members needs --model"),
    (["train", "hover", "--model", MODEL, "--members", "0"], "--members must be at least 1"),
    (["eval", "hover", "--policy", "v1", "--model", "nope"], "unknown model 'nope'"),
    (["eval", "hover", "--policy", "v1", "--randomize"], "--randomize needs --model"),
    (["eval", "hover", "--policy", "v1", "--model", MODEL, "--members", "0"], "--members must be at least 1"),
    (["eval", "hover", "--policy", "v99", "--model", MODEL], "v99"),
    (["eval", "hover", "--policy", "v1", "--model", MODEL, "--seed", "-1"], "--seed must be >= 0"),
    (["eval", "hover", "--policy", "v1", "--episodes", "2", "--seed", "-1"], "--seed must be >= 0"),
    (["eval", "hover", "--policy", "v1", "--model", MODEL, "--start", "1", "1", "1"], "do not apply"),
])
def test_bad_input_is_one_line_and_writes_nothing(policies: Path, argv: list[str], words: str,
                                                  capsys: pytest.CaptureFixture) -> None:
    before = _tree(policies)
    capsys.readouterr()
    assert run(argv) == 2
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and words.lower() in lines[0].lower(), err
    assert not out.strip()
    assert _tree(policies) == before
