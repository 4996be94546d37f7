"""`cfrl train hover --disturbance …`: the wind reaches the training env and the manifest,
and `cfrl robustness` tells such a policy from a calm one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.policy import load_policy
from cfrl.rl.hover.wind import TrainingWind
from cfrl.services.hover import train_hover_job, training_wind
from cfrl.services.robustness import training_disturbance
from cfrl.sim.disturbances import force_at, from_dict

# an artifact-sized run, as the hover job's own tests use: it is about what is recorded
TINY = {"n_envs": 16, "learning_starts": 32, "gradient_steps": 2, "first_eval": None, "eval_every": 64,
        "eval_steps": 4, "eval_random_starts": 1, "final_eval_steps": 4,
        "env": {"step_timeout_s": 0.1, "max_steps": 3}}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("policies")
    wind = TrainingWind(kind="switching", magnitude_n=0.03, axes=("x", "z", "xyz"), switch_every=2)
    s = train_hover_job(approach="closed-loop", config="fast", timesteps=128, seed=5, root=root,
                        overrides=TINY, disturbance=wind)
    return root, s


def test_the_manifest_records_the_wind_and_its_schedule(trained: tuple[Path, dict]) -> None:
    root, s = trained
    m = json.loads((root / "hover" / s["version"] / "manifest.json").read_text())
    d = m["disturbance"]
    assert d["kind"] == "switching" and d["magnitude_n"] == 0.03 and d["seed"] == 5
    assert d["switch_every_steps"] == 2 and d["axes"] == ["x", "z", "xyz"]
    assert "--disturbance switching --magnitude 0.03 --axes x,z,xyz --switch-every 2" in m["reproduce"]
    assert s["disturbance"] == d
    # the env's force steps are the recorded schedule: 3 actions of at most 0.1 s, a switch
    # every 2 periods of 20 ms
    env = HoverEnvConfig.from_dict(m["config"]["env"])
    sched = from_dict(d["schedule"])
    assert sched.switch_every_s == pytest.approx(0.04)
    t = np.arange(0.0, 0.3, 0.002) + 0.001
    f_env = np.zeros((len(t), 3))
    for step in env.disturbance:
        on = (t >= step.start_s) & (t < step.start_s + step.duration_s)
        f_env[on] += step.force_n
    np.testing.assert_allclose(f_env, force_at(sched, t), atol=1e-15)
    assert np.allclose(np.linalg.norm(f_env, axis=1), 0.03)


def test_robustness_knows_which_policy_trained_under_wind(trained: tuple[Path, dict]) -> None:
    root, s = trained
    got = training_disturbance(load_policy(s["version"], root))
    assert got is not None and got["kind"] == "switching" and got["magnitude_n"] == 0.03


@pytest.mark.parametrize(("argv", "message"), [
    (["--disturbance", "gust"], "unknown training disturbance"),
    (["--disturbance", "switching", "--axes", "x"], "at least two axes"),
    (["--disturbance", "step", "--axes", "x,z"], "one axis"),
    (["--disturbance", "switching", "--magnitude", "5"], "within ±1 N"),
    (["--disturbance", "switching", "--switch-order", "sideways"], "switching order"),
])
def test_bad_wind_is_refused_before_training(argv: list[str], message: str,
                                             capsys: pytest.CaptureFixture) -> None:
    assert run(["train", "hover", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_cli_wind_options_make_the_training_wind() -> None:
    # what `cfrl train hover --disturbance switching --magnitude 0.03 --axes x,z` hands the job
    wind = training_wind("switching", 0.03, "x,z", 25, "random")
    assert wind == TrainingWind(kind="switching", magnitude_n=0.03, axes=("x", "z"), switch_every=25)
