"""The artifacts shipped under policies/ load, verify and do what docs/artifacts.md says."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"  # as tests/cli/conftest.py


def test_every_shipped_version_verifies(shipped: Path, capsys: pytest.CaptureFixture) -> None:
    from cfrl.rl.common.registry import list_versions, resolve

    for kind in ("gains", "hover"):
        names = list_versions(kind, shipped)
        assert names, f"nothing shipped under policies/{kind}"
        for name in names:
            assert resolve(kind, name, shipped).manifest["version"] == name


def _fixed_point(policy: str, root: Path) -> np.ndarray:
    """Where a closed-loop policy stops asking to move, from its network alone: iterate
    p ← p + action_scale · a(p) at rest (zero attitude, velocity and rates) until it settles.
    A second implementation of the policy's end point: no simulator, no controller."""
    from cfrl.rl.hover.policy import load_policy

    pol = load_policy(policy, root)
    p = np.asarray(pol.env.start, dtype=float)
    for _ in range(400):
        obs = np.zeros((1, 12))
        obs[0, :3] = p
        step = pol.env.action_scale * pol.act_batch(obs)[0]
        p = p + step
    assert np.linalg.norm(step) < 1e-6, "the policy has no fixed point at rest"
    return p


@pytest.mark.timeout(120)
def test_shipped_hover_policy_flies_sim_to_its_fixed_point(shipped: Path, tmp_path: Path,
                                                          printed_json) -> None:
    from cfrl.telemetry import read_flight

    log = tmp_path / "hover.mcap"
    assert run(["hover", "--policy", "v1", "--uri", "sim://?deck=lighthouse", "--tolerance", "0.1", "--json",
                "--log", str(log)]) == 0
    out = printed_json()
    assert out["approach"] == "closed-loop"
    star = _fixed_point("v1", shipped)
    f = read_flight(log)
    end = next(e.t for e in f.events if e.phase == "trajectory_end")
    truth = f.log_blocks["truth"]
    i = int(np.searchsorted(truth.t, end)) - 1
    pos = np.array([truth.columns[f"simTruth.{a}"][i] for a in "xyz"])
    # A closed-loop action ends once the estimate is within reach_tol_m (2 cm) of pos + Δ, and
    # near the fixed point Δ depends on the drone's velocity too (not zero in flight): the
    # drone ends within two reach tolerances of the fixed point, plus the Mellinger's hover
    # error (< 1 cm, tests/sim/test_backends.py) — 5 cm.  Measured 3.2 cm.
    assert np.linalg.norm(pos - star) < 2 * 0.02 + 0.01, (pos, star)
    # The simulated Lighthouse estimate has 1.5 mm noise per axis: the distance by estimate
    # and by ground truth agree to 3σ·√3 ≈ 8 mm.
    assert abs(out["final_distance_m"] - out["truth_final_distance_m"]) < 0.008


def _close(got: float | None, want: float | None, tol: float = 1e-6) -> bool:
    if want is None or got is None:
        return got is want
    return abs(got - want) <= tol


@pytest.mark.timeout(600)  # 2 × 120 closed-loop actions: ~15 s idle, minutes on a loaded host
@pytest.mark.parametrize("version", ["v1", "v2", "v3", "v8", "v9", "v12", "v14"])
def test_shipped_hover_evaluation_reruns_to_1e_6(shipped: Path, version: str) -> None:
    """The manifest's recorded evaluation is what the shipped weights fly today (1e-6)."""
    from cfrl.services.hover import rerun_recorded_evaluation

    recorded = json.loads((shipped / "hover" / version / "manifest.json").read_text())["evaluation"]
    again = rerun_recorded_evaluation(version, shipped)
    assert again["steps"] == recorded["steps"] and again["converged"] == recorded["converged"]
    for got, want in zip(again["episodes"], recorded["episodes"], strict=True):
        assert got["start"] == want["start"] and got["steps"] == want["steps"]
        assert got["crashed"] == want["crashed"]
        for key in ("final_distance_m", "reward_per_step", "time_to_reach_s"):
            assert _close(got[key], want[key]), (version, want["start"], key, got[key], want[key])


@pytest.mark.timeout(600)
def test_shipped_gain_set_evaluation_reruns_to_1e_6(shipped: Path) -> None:
    """policies/gains/v1's report (helix RMSE and step table for the tuned, default and
    random-initial sets) is what those gains fly today, on the recorded evaluation config."""
    from cfrl.control.gains import NAMED_SETS
    from cfrl.rl.common.registry import resolve_gains
    from cfrl.rl.tune.config import EvalConfig
    from cfrl.services.tune import evaluate

    rep = json.loads((shipped / "gains" / "v1" / "report.json").read_text())
    base = NAMED_SETS[rep["defaults"]]
    assert resolve_gains("v1", shipped)[1] == base.replace(**rep["gains"]["tuned"])
    ev = EvalConfig(**rep["eval"])
    for name in ("tuned", "default", "random"):
        e = evaluate(base.replace(**rep["gains"][name]), ev)
        for a in "xyz":
            assert _close(e.helix_rmse_m[a], rep["helix_rmse_m"][name][a]), (name, a)
        for key, value in e.step_metrics.to_dict().items():
            assert _close(value, rep["step"][name][key]), (name, key)
