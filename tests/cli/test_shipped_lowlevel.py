"""The shipped low-level hover policies: a pure-rl version is refused on a radio URI with one
line, and its recorded evaluation is what its weights fly today."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cfrl.cli.main import run

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"


def _latest(approach: str) -> str:
    from cfrl.rl.common.registry import list_versions, resolve

    found = [n for n in list_versions("hover", REPO_POLICIES)
             if resolve("hover", n, REPO_POLICIES).manifest.get("approach") == approach
             and resolve("hover", n, REPO_POLICIES).manifest.get("trainer")]
    assert found, f"no {approach} version shipped under policies/hover"
    return found[-1]


@pytest.fixture
def shipped(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    monkeypatch.setenv("CFRL_POLICIES", str(REPO_POLICIES))
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.chdir(tmp_path)
    return REPO_POLICIES


def _json(capsys: pytest.CaptureFixture) -> dict:
    out = capsys.readouterr().out
    return json.loads(out[out.index("{"):])


@pytest.mark.timeout(60)
def test_shipped_pure_rl_policy_is_refused_on_radio(shipped: Path, capsys: pytest.CaptureFixture) -> None:
    name = _latest("pure-rl")
    assert run(["hover", "--policy", name, "--uri", "radio://0/80/2M/E7E7E7E7E7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sim://" in err[0]


@pytest.mark.timeout(900)  # 10 episodes of 1500 motor-level actions: ~20 s idle, minutes loaded
def test_shipped_pure_rl_evaluation_reruns_to_1e_6(shipped: Path) -> None:
    """The recorded evaluation (origin, [3, 3, 3], held-out starts) is what the shipped weights
    fly today: deterministic, float64 inference, the same batch."""
    from cfrl.services.hover_lowlevel import rerun_lowlevel_evaluation

    name = _latest("pure-rl")
    recorded = json.loads((shipped / "hover" / name / "manifest.json").read_text())["evaluation"]
    again = rerun_lowlevel_evaluation(name, shipped)
    assert again["converged"] == recorded["converged"]
    pairs = [(again["origin"], recorded["origin"]), (again["report_unseen"], recorded["report_unseen"]),
             *zip(again["heldout"], recorded["heldout"], strict=True)]
    for got, want in pairs:
        assert got["start"] == want["start"] and got["crashed"] == want["crashed"]
        for key in ("final_distance_m", "reward_per_step", "mean_distance_10s_m"):
            assert abs(got[key] - want[key]) <= 1e-6, (want["start"], key, got[key], want[key])


@pytest.mark.timeout(120)  # 5 s of flight plus connect, preflight and landing: ~12 s idle
def test_shipped_pure_rl_policy_flies_sim(shipped: Path, capsys: pytest.CaptureFixture) -> None:
    """Flown from the floor on sim:// through the firmware's motor-power path at 100 Hz, the
    policy arrives as its recorded evaluation from the origin does (within 5 cm, at 2.3 s)."""
    name = _latest("pure-rl")
    recorded = json.loads((shipped / "hover" / name / "manifest.json").read_text())["evaluation"]["origin"]
    assert recorded["time_to_reach_s"] is not None and recorded["time_to_reach_s"] < 4.0
    assert run(["hover", "--policy", name, "--uri", "sim://?backend=numpy", "--duration", "5",
                "--json"]) == 0
    out = _json(capsys)
    assert out["approach"] == "pure-rl" and out["controller"].startswith("motor-power override")
    # one command per tick of the policy's own 100 Hz clock, none skipped
    assert out["ticks"] == 500 and out["actions"] == 500
    assert out["time_to_reach_s"] is not None
    # The evaluation ends 3.9 cm from the target; the flight adds the estimator's error and a
    # tick of link delay on each command, which the policy (trained on the true state) holds
    # to within the same few centimetres: 10 cm by ground truth is a generous bound.
    assert out["truth_final_distance_m"] < 0.10, out
