"""A tiny training run writes a complete hover version that load_policy and the CLI load;
a tampered one is refused."""

from __future__ import annotations

import csv
import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.errors import ArtifactError
from cfrl.rl.common.policy import WEIGHTS_FILE
from cfrl.rl.hover.policy import load_policy
from cfrl.services.hover import eval_hover_job, train_hover_job

# A hundred transitions, one evaluation at the end, short episodes: the run is about the
# artifact, not about learning.
TINY = {"n_envs": 16, "learning_starts": 32, "gradient_steps": 2, "first_eval": None, "eval_every": 128,
        "eval_steps": 4, "eval_random_starts": 1, "final_eval_steps": 4,
        "env": {"step_timeout_s": 0.1, "max_steps": 3}}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("policies")
    seen: list[int] = []
    s = train_hover_job(approach="closed-loop", config="fast", timesteps=128, seed=3, root=root,
                        keep_zip=True, overrides=TINY, progress=lambda n, total, info: seen.append(n))
    assert seen and seen[-1] == 128
    return root, s


@pytest.fixture
def policies_env(trained: tuple[Path, dict], monkeypatch: pytest.MonkeyPatch) -> Path:
    root = trained[0]
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    return root


def test_training_writes_a_complete_version(trained: tuple[Path, dict]) -> None:
    root, s = trained
    assert s["version"] == "v1" and s["timesteps"] == 128
    vdir = root / "hover" / "v1"
    names = {p.name for p in vdir.iterdir()}
    assert names == {"manifest.json", "version.sha256", WEIGHTS_FILE, "learning_curve.csv",
                     "learning_curve.png",
                     "trajectories.png", "sb3_model.zip"}
    m = json.loads((vdir / "manifest.json").read_text())
    assert set(m["files"]) == names - {"manifest.json", "version.sha256"}
    assert m["approach"] == "closed-loop" and m["seed"] == 3 and m["wall_time_s"] > 0
    assert m["config"]["env"]["approach"] == "closed-loop" and m["config"]["train"]["name"] == "fast"
    assert m["config"]["train"]["n_envs"] == 16 and m["config"]["env"]["step_timeout_s"] == 0.1
    starts = [e["start"] for e in m["evaluation"]["episodes"]]
    assert starts == [[0.0, 0.0, 0.0], [3.0, 3.0, 3.0]]
    # the recorded evaluation is what the written weights fly (loaded as `cfrl hover` loads
    # them, not the SB3 model that was evaluated at training time): equal to 1e-6
    from cfrl.services.hover import rerun_recorded_evaluation

    again = rerun_recorded_evaluation("v1", root)
    for got, want in zip(again["episodes"], m["evaluation"]["episodes"], strict=True):
        assert got["start"] == want["start"] and got["steps"] == want["steps"]
        for key in ("final_distance_m", "reward_per_step"):
            assert abs(got[key] - want[key]) <= 1e-6, (key, got[key], want[key])
    assert m["policy"]["observation_layout"][:3] == ["x", "y", "z"]
    assert m["policy"]["control_hz"] == 50.0 and m["policy"]["action_scale"] == 0.05
    assert m["export_check_max_abs_diff"] < 1e-5
    rows = list(csv.DictReader((vdir / "learning_curve.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [128]
    assert m["weights_from_timestep"] == 128
    assert (vdir / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"


def test_load_policy_resolves_and_acts_without_unpickling(policies_env: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a policy for flying must not be unpickled")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    import torch

    monkeypatch.setattr(torch, "load", refuse)
    by_name = load_policy("v1")
    latest = load_policy("latest")
    by_path = load_policy(str(policies_env / "hover" / "v1"))
    assert by_name.weights_sha256 == latest.weights_sha256 == by_path.weights_sha256
    state = np.array([0.2, -0.1, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0], dtype=float)
    a = by_name.act(state)
    assert a.shape == (3,) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_allclose(by_name.setpoint(state), state[:3] + 0.05 * a, atol=1e-6)
    assert by_name.approach == "closed-loop" and by_name.control_hz == 50.0
    np.testing.assert_allclose(by_name.target, [0.0, 0.0, 1.0])
    # another target: the policy sees the state shifted to its own
    shifted = by_name.act(state + np.r_[1.0, 1.0, 0.0, np.zeros(9)], target=[1.0, 1.0, 1.0])
    np.testing.assert_allclose(shifted, a, atol=1e-6)


def test_resume_zip_holds_the_last_model(trained: tuple[Path, dict]) -> None:
    """The SB3 zip (never used to fly) resumes where training ended."""
    from stable_baselines3 import TD3

    root, s = trained
    model = TD3.load(root / "hover" / "v1" / "sb3_model.zip", device="cpu")
    assert model.num_timesteps == s["timesteps"]
    assert model.policy.actor.mu[0].in_features == 12 and model.policy.actor.mu[-2].out_features == 3


def test_tampered_weights_are_refused(trained: tuple[Path, dict], tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    root, _ = trained
    bad_root = tmp_path / "policies"
    shutil.copytree(root / "hover" / "v1", bad_root / "hover" / "v1")
    w = bad_root / "hover" / "v1" / WEIGHTS_FILE
    blob = bytearray(w.read_bytes())
    blob[-1] ^= 0x01  # one bit of one weight
    w.write_bytes(bytes(blob))
    with pytest.raises(ArtifactError, match="sha256"):
        load_policy("v1", root=bad_root)
    monkeypatch.setenv("CFRL_POLICIES", str(bad_root))
    assert run(["eval", "hover", "--policy", "v1", "--max-steps", "1"]) == 2
    assert "sha256" in capsys.readouterr().err


def test_weights_outside_the_manifest_are_refused(trained: tuple[Path, dict], tmp_path: Path) -> None:
    root, _ = trained
    vdir = tmp_path / "hover" / "v1"
    shutil.copytree(root / "hover" / "v1", vdir)
    m = json.loads((vdir / "manifest.json").read_text())
    m["policy"]["file"] = "other.safetensors"
    shutil.copy(vdir / WEIGHTS_FILE, vdir / "other.safetensors")
    (vdir / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ArtifactError, match="other.safetensors is not listed"):
        load_policy(str(vdir))


def test_smoke_eval_job_and_cli(policies_env: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    s = eval_hover_job("v1", start=(0.0, 0.0, 1.0), episodes=2, steps=3)
    assert s["results"][0]["episodes"] == 2 and len(s["episodes"]) == 2
    assert s["episodes"][0]["start"] == [0.0, 0.0, 1.0] and s["episodes"][1]["start"] != [0.0, 0.0, 1.0]
    assert s["episodes"][0]["steps"] == 3
    png = tmp_path / "traj.png"
    assert run(["eval", "hover", "--policy", "v1", "--start", "3", "3", "3", "--max-steps", "2",
                "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["policy"] == "v1" and out["results"][0]["start"] == [3.0, 3.0, 3.0]
    # the CLI prints the job's figures: the same evaluation called directly
    direct = eval_hover_job("v1", start=(3.0, 3.0, 3.0), steps=2)
    assert out["results"] == direct["results"]
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert run(["eval", "hover", "--policy", "v1", "--max-steps", "2"]) == 0
    table = capsys.readouterr().out
    assert "final distance" in table and "3, 3, 3" in table


def test_policies_list_and_show(policies_env: Path, capsys: pytest.CaptureFixture) -> None:
    assert run(["policies", "list", "--kind", "hover", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["versions"]
    assert [(r["version"], r["approach"], r["valid"]) for r in rows] == [("v1", "closed-loop", True)]
    assert run(["policies", "show", "v1", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["verified"] and shown["manifest"]["policy"]["file"] == WEIGHTS_FILE
    assert run(["policies", "show", "v9"]) == 2
    assert "no hover version v9" in capsys.readouterr().err


def test_train_cli_refuses_unknown_names(capsys: pytest.CaptureFixture) -> None:
    assert run(["train", "hover", "--approach", "teleport"]) == 2
    assert "unknown approach" in capsys.readouterr().err
    assert run(["train", "hover", "--config", "slow"]) == 2
    assert "unknown config" in capsys.readouterr().err


def test_a_version_that_missed_the_bar_is_named_with_how_far() -> None:
    from cfrl.services.hover import not_converged_line

    eps = [{"final_distance_m": 0.062, "crashed": False}, {"final_distance_m": 0.031, "crashed": True}]
    line = not_converged_line({"version": "v7", "converged": False, "evaluation": eps})
    assert line == ("v7 was written but did not converge: from its start it ended 6.2 cm from the target "
                    "(bar 5 cm); from the unseen start it crashed (bar 10 cm); train longer (--timesteps) "
                    "or with another --seed before flying it")
    assert not_converged_line({"version": "v8", "converged": True, "evaluation": eps}) is None
