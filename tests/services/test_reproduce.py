"""``cfrl policies reproduce``: a version remade from its manifest's recipe, compared."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from training_kit import assert_written_and_judged

from cfrl import maths_pin
from cfrl.errors import ArtifactError, ConfigError
from cfrl.rl.common import provenance
from cfrl.services import reproduce as rp

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A closed-loop version trained from CLI flags only (so its reproduce line is its recipe)."""
    from cfrl.services.hover import train_hover_job

    root = tmp_path_factory.mktemp("policies")
    train_hover_job(approach="closed-loop", config="fast", timesteps=128, seed=3, root=root)
    return root


def test_a_version_remade_at_the_same_commit_has_its_own_bytes(made: Path, tmp_path: Path) -> None:
    keep = tmp_path / "remade"
    s = rp.reproduce("v1", root=made, keep=keep, timeout_s=600)
    assert s["verdict"] == "identical" and s["bytes_equal"] and s["first_difference"] is None
    # the line it ran is the manifest's, completed with the gain set the manifest recorded
    assert s["recipe"].startswith("cfrl train hover --approach closed-loop --config fast "
                                  "--timesteps 128 --seed 3")
    assert s["recipe"].endswith("--gains firmware") and s["recipe_source"] == "manifest+gains"
    assert s["files_equal"]["actor.safetensors"] and all(row["within"] for row in s["quality"])
    assert {row["figure"] for row in s["quality"]} == {"final_distance_m[0,0,0]", "final_distance_m[3,3,3]"}
    stored = made / "hover" / "v1" / "actor.safetensors"
    assert (keep / "actor.safetensors").read_bytes() == stored.read_bytes()
    # made and remade by this same code on this machine: nothing differs in the software
    assert s["software_differences"] == [] and s["wall_cap_s"] is None
    # the policies folder it read is left as it was: still one version
    assert sorted(p.name for p in (made / "hover").iterdir()) == ["v1"]


def test_a_version_made_unpinned_is_remade_unpinned(tmp_path: Path) -> None:
    # made as every version before the pins was made: the pinning off, nothing pinned; this test's
    # own process and environment are pinned (importing cfrl pins them), the remake must not be
    root = tmp_path / "policies"
    env = dict(maths_pin.as_made(None, dict(os.environ)), CFRL_POLICIES=str(root))
    argv = ["train", "hover", "--approach", "closed-loop", "--config", "fast", "--timesteps", "128",
            "--seed", "5", "--json"]
    proc = subprocess.run([sys.executable, "-m", "cfrl.cli.main", *argv], env=env,
                          capture_output=True, text=True, timeout=600)
    # 128 timesteps: written, and exit 9 unless it converged
    made = assert_written_and_judged(proc.returncode, proc.stderr, root)
    unpinned = {k: None for k in maths_pin.PINS}
    assert {k: made["software"]["maths_dispatch"][k] for k in maths_pin.PINS} == unpinned
    keep = tmp_path / "remade"
    s = rp.reproduce("v1", root=root, keep=keep, timeout_s=600)
    assert s["maths_dispatch"] == unpinned
    remade = json.loads((keep / "manifest.json").read_text(encoding="utf-8"))["software"]["maths_dispatch"]
    assert {k: remade[k] for k in maths_pin.PINS} == unpinned
    assert s["verdict"] == "identical" and s["software_differences"] == []
    if maths_pin.cpu_has_avx2_fma():
        # this process is pinned: the remake did not just inherit its environment
        assert os.environ.get("MKL_CBWR") == "AVX2"


def test_a_changed_recipe_is_different_and_names_the_tensor(made: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    # another seed stands for a code change that moves the training: other weights, other flights
    real = rp.recipe

    def other_seed(kind: str, manifest: dict) -> rp.Recipe:
        r = real(kind, manifest)
        args = list(r.args)
        args[args.index("--seed") + 1] = "4"
        return rp.Recipe(args, r.source)

    monkeypatch.setattr(rp, "recipe", other_seed)
    with pytest.raises(rp.NotReproduced) as info:
        rp.reproduce("v1", root=made, tolerance_m=0.0, timeout_s=600)
    s = info.value.summary  # type: ignore[attr-defined]
    assert info.value.exit_code == 8
    assert s["verdict"] == "different" and not s["bytes_equal"]
    assert s["first_difference"].startswith("tensor ") and "largest difference" in s["first_difference"]
    assert "does not reproduce" in str(info.value)


def test_first_difference_names_the_gain_and_its_change(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    gains = {"ctrlMel.kp_xy": 0.4, "ctrlMel.kd_xy": 0.2}
    (a / "gains.json").write_text(json.dumps(gains))
    (b / "gains.json").write_text(json.dumps({**gains, "ctrlMel.kp_xy": 0.4 * 1.0046}))
    assert rp.first_difference("gains", a, b) == "ctrlMel.kp_xy: 0.4 stored, 0.40184 remade (+0.46 %)"
    (b / "gains.json").write_text(json.dumps(gains))
    assert rp.first_difference("gains", a, b) is None


def test_first_difference_names_the_tensor_and_its_largest_change(tmp_path: Path) -> None:
    from safetensors.numpy import save_file

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    w = {"l0.weight": np.zeros((2, 2), dtype=np.float32), "l1.weight": np.ones(3, dtype=np.float32)}
    save_file(w, str(a / "actor.safetensors"))
    w2 = {**w, "l1.weight": np.array([1.0, 1.25, 1.0], dtype=np.float32)}
    save_file(w2, str(b / "actor.safetensors"))
    assert rp.first_difference("hover", a, b) == "tensor l1.weight: largest difference 0.25"


def test_judge_holds_distances_to_the_tolerance_and_fractions_to_two_points() -> None:
    rows = rp.judge({"final_distance_m[0,0,0]": 0.030, "population_unstable_fraction": 0.01},
                    {"final_distance_m[0,0,0]": 0.036, "population_unstable_fraction": 0.02}, 0.005)
    by = {r["figure"]: r for r in rows}
    assert not by["final_distance_m[0,0,0]"]["within"]  # 6 mm > 5 mm
    assert by["population_unstable_fraction"]["within"]  # 1 point <= 2 points
    # a figure only one side has is not within anything
    assert not rp.judge({"x_m": 0.1}, {}, 1.0)[0]["within"]


def test_a_tune_manifest_without_a_line_gets_its_recipe_from_its_fields() -> None:
    m = json.loads((ROOT / "policies" / "gains" / "v1" / "manifest.json").read_text())
    r = rp.recipe("gains", m)
    assert r.source == "fields"
    assert r.line == "cfrl tune --sim --config report --seed 0 --timesteps 1000 --model cf2x --no-trim"
    m5 = json.loads((ROOT / "policies" / "gains" / "v5" / "manifest.json").read_text())
    assert rp.recipe("gains", m5).line == ("cfrl tune --sim --config fast --seed 0 --timesteps 1000 "
                                           "--model nanobench-cf21-fwcal --trim")
    # a trimmed set has its own line
    m4 = json.loads((ROOT / "policies" / "gains" / "v4" / "manifest.json").read_text())
    assert rp.recipe("gains", m4).line == "cfrl gains trim --model nanobench-cf21-fwcal --gains firmware"


def test_a_recipe_that_stops_on_wall_time_says_so() -> None:
    # hover v10's line: where it stops depends on the host's speed
    m = {"reproduce": "cfrl train hover --approach rates --config fast --seed 0 --timesteps 4500000 "
                      "--max-wall-s 1500 --gains v5 --model nanobench-cf21-fwcal --randomize --members 20"}
    assert rp.recipe("hover", m).wall_cap_s == 1500.0
    assert rp.Recipe(["train", "hover", "--max-wall-s=90.5"], "manifest").wall_cap_s == 90.5
    assert rp.recipe("hover", {"reproduce": "cfrl train hover --approach rates --seed 0"}).wall_cap_s is None


def test_a_version_trained_with_overrides_has_no_recipe() -> None:
    m = {"reproduce": "cfrl train hover --approach closed-loop --config fast --seed 0",
         "reproduce_overrides": {"n_envs": 16}}
    with pytest.raises(ArtifactError, match="n_envs"):
        rp.recipe("hover", m)
    with pytest.raises(ArtifactError, match="no recipe"):
        rp.recipe("gains", {})


def test_bad_inputs_are_refused_before_any_training(made: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="kind"):
        rp.reproduce("v1", kind="wings", root=made)
    with pytest.raises(ConfigError, match="tolerance"):
        rp.reproduce("v1", root=made, tolerance_m=-1.0)
    with pytest.raises(ConfigError, match="exists"):
        rp.reproduce("v1", root=made, keep=tmp_path)
    with pytest.raises(ArtifactError):
        rp.reproduce("v99", root=made)


def test_a_version_records_the_threads_its_learner_trained_with(made: Path) -> None:
    import torch

    m = json.loads((made / "hover" / "v1" / "manifest.json").read_text(encoding="utf-8"))
    # the learner's own count (its config's), whatever the process's was around it
    assert m["software"]["torch_threads"] == m["config"]["train"]["torch_threads"] == 1
    old = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert provenance.software(torch_threads=1)["torch_threads"] == 1
        assert provenance.software()["torch_threads"] == 2
    finally:
        torch.set_num_threads(old)


def test_software_record_names_commit_cpu_and_threads_and_its_differences() -> None:
    s = provenance.software()
    assert {"cfrl", "torch", "numpy", "commit", "cpu", "torch_threads"} <= set(s)
    assert s["torch_threads"] >= 1 and isinstance(s["cpu"]["flags"], list)
    older = {"cfrl": s["cfrl"], "torch": "2.0.0"}
    lines = provenance.differences(older, s)
    assert f"torch: 2.0.0 when made, {s['torch']} now" in lines
    assert any(line.startswith("commit: not recorded when made") for line in lines)


def test_config_differences_name_each_changed_setting_by_its_path() -> None:
    stored = {"name": "fast", "train": {"patience": 2, "hidden": [64, 64]}, "env": {"history": 8}}
    remade = {"name": "fast", "train": {"patience": 1, "hidden": [64, 64], "symmetry_weight": 1.0},
              "env": {"history": 8}}
    assert rp.config_differences(stored, remade) == [
        "train.patience: 2 stored, 1 remade", "train.symmetry_weight: None stored, 1.0 remade"]
    assert rp.config_differences(stored, stored) == []
