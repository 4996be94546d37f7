"""Honest verdicts: a flight that flew but missed exits 7 with one line, after its results;
a take-off that stalls says what it measured and why (issue 24)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cfrl.cli.main import run
from cfrl.services.verdict import hover_verdict, rmse_verdict, step_verdict

FWCAL_URI = "sim://?deck=lighthouse&model=nanobench-cf21-fwcal"


def test_the_verdicts_judge_their_bars() -> None:
    assert hover_verdict(0.049, 0.05)["passed"] and not hover_verdict(0.051, 0.05)["passed"]
    assert not hover_verdict(float("nan"), 0.05)["passed"]
    v = rmse_verdict({"x": 0.004, "y": 0.012, "z": 0.001}, 0.01)
    assert not v["passed"] and "y 12.0 mm" in v["reason"] and "x" not in v["reason"].split(":")[1]
    assert rmse_verdict({"x": 0.004, "y": 0.009, "z": 0.001}, 0.01)["passed"]
    assert rmse_verdict({"x": 1.0}, None) is None


def _step(rise: float, final_error: float, size: float = 0.5, peak: float = 1.0,
          rmse: float = 0.05) -> dict:
    return {"rise_time_s": rise, "peak": peak, "axis": "z", "size_m": size,
            "final_error_m": final_error, "rmse_m": {"x": 0.001, "y": 0.001, "z": rmse}}


def test_a_step_must_reach_ninety_percent_and_end_near_its_target() -> None:
    # python-control's 10-90 % rise time is NaN for a response that never got to 90 %
    v = step_verdict(_step(float("nan"), -0.30, peak=0.41), None)
    assert not v["passed"] and v["reason"] == ("the +0.5 m step along z never reached 90 % of it "
                                               "(its peak was 41 %) and ended -30.0 cm from its "
                                               "target, more than the 5 cm it may end off")
    # a tenth of a 0.5 m step is 5 cm; a 5 cm step may still end 2 cm off (the floor)
    assert step_verdict(_step(0.6, 0.049), None)["passed"]
    assert not step_verdict(_step(0.6, -0.051), None)["passed"]
    assert step_verdict(_step(0.6, 0.019, size=0.05), None)["hold_m"] == pytest.approx(0.02)
    assert step_verdict(_step(0.6, 0.019, size=-0.05), None)["passed"]
    assert not step_verdict(_step(0.6, 0.021, size=0.05), None)["passed"]
    assert not step_verdict(_step(0.6, float("nan")), None)["passed"]
    # --max-rmse adds its bar to the two
    v = step_verdict(_step(0.6, 0.0, rmse=0.12), 0.1)
    assert not v["passed"] and v["reason"].startswith("tracking RMSE above the --max-rmse bar")
    assert step_verdict(_step(0.6, 0.0, rmse=0.09), 0.1)["passed"]


@pytest.mark.timeout(240)
def test_a_step_that_never_arrives_exits_7_after_its_results(
        shipped: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # x-y position gains a two-hundredth of the firmware's (kp_xy 0.4 → 0.002 N/m, kd_xy
    # 0.2 → 0.002 N s/m, no integral): 50 cm of error asks for 1 mN, 0.04 m/s² on the 27 g
    # CF2X, so in 3 s it covers at most 0.17 m of a 0.5 m sideways step; z keeps its gains,
    # so it takes off and lands as usual.
    weak = tmp_path / "weak.json"
    weak.write_text(json.dumps({"kp_xy": 0.002, "kd_xy": 0.002, "ki_xy": 0.0}))
    code = run(["fly", "step", "--axis", "x", "--size", "0.5", "--deck", "lighthouse",
                "--uri", "sim://?deck=lighthouse", "--gains", str(weak), "--settle", "1",
                "--duration", "3", "--json"])
    cap = capsys.readouterr()
    out = json.loads(cap.out[cap.out.index("{"):])
    assert code == 7, cap.err
    # JSON has no NaN: the rise time python-control could not give is null
    assert out["verdict"]["passed"] is False and out["rise_time_s"] is None
    assert out["peak"] < 0.17 / 0.5 and out["final_error_m"] < -0.5 + 0.17
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "the +0.5 m step along x never reached 90 % of it" in err[0]


@pytest.mark.timeout(240)
def test_a_stalled_takeoff_names_its_height_and_the_feed_forward(shipped: Path,
                                                                 capsys: pytest.CaptureFixture) -> None:
    # The firmware's default feed-forward on the calibrated CF2.1: the real trefoil flight
    # holds ~9.6 cm under its setpoint; the take-off to 0.5 m stalls about that far below.
    code = run(["fly", "helix", "--deck", "lighthouse", "--uri", FWCAL_URI, "--gains", "firmware"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 7
    assert len(err) == 1 and "hovered at 0.4" in err[0] and "below the take-off height" in err[0]
    assert "cfrl gains trim" in err[0] and err[0].endswith("landed")


@pytest.mark.timeout(240)
def test_a_hover_that_misses_its_tolerance_exits_7_after_its_results(shipped: Path,
                                                                     capsys: pytest.CaptureFixture) -> None:
    # The CF2X's own v1 on the CF2X, held to a 1 mm bar it cannot meet (the Lighthouse
    # estimate alone has 1.5 mm of noise per axis): the flight's results print, then one line.
    code = run(["hover", "--policy", "v1", "--uri", "sim://?deck=lighthouse", "--duration", "3",
                "--tolerance", "0.001", "--json"])
    cap = capsys.readouterr()
    out = json.loads(cap.out[cap.out.index("{"):])
    assert code == 7
    assert out["verdict"]["passed"] is False and out["final_distance_m"] > 0.001
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "missed the target" in err[0] and "--tolerance" in err[0]


@pytest.mark.parametrize("argv, flag", [
    (["hover", "--policy", "v1", "--target", "nan", "0", "1"], "--target"),
    (["hover", "--policy", "v1", "--duration", "nan"], "--duration"),
    (["hover", "--policy", "v1", "--duration", "1e-9"], "--duration"),
    (["hover", "--policy", "v1", "--tolerance", "0"], "--tolerance"),
    (["fly", "helix", "--radius", "nan"], "--radius"),
    (["fly", "helix", "--turns", "inf"], "--turns"),
    (["fly", "helix", "--height", "nan"], "--height"),
    (["fly", "helix", "--max-rmse", "-1"], "--max-rmse"),
    (["fly", "step", "--size", "nan"], "--size"),
    (["fly", "step", "--settle", "nan"], "--settle"),
])
@pytest.mark.timeout(60)
def test_a_non_finite_or_out_of_range_number_is_refused_before_connecting(
        shipped: Path, argv: list[str], flag: str, capsys: pytest.CaptureFixture) -> None:
    # a URI that cannot connect: a refusal that came after connecting would be exit 4
    code = run([*argv, "--uri", "radio://0/80/2M/E7E7E7E7E7"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and flag in err[0]


@pytest.mark.timeout(240)
def test_a_helix_that_misses_by_a_third_of_its_radius_exits_7_without_a_bar(
        shipped: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # Position gains a twentieth of the firmware's (kp_xy 0.4 → 0.02, kd_xy 0.2 → 0.01, no
    # integral): the thrust tilts by about 0.002 rad per cm of error, so a 4 s lap of the 0.3 m
    # helix (0.47 m/s) is barely followed and the x/y RMSE is a large part of the radius; z
    # keeps its firmware gains, so it takes off and lands as usual.
    weak = tmp_path / "weak.json"
    weak.write_text(json.dumps({"kp_xy": 0.02, "kd_xy": 0.01, "ki_xy": 0.0}))
    code = run(["fly", "helix", "--deck", "lighthouse", "--gains", str(weak), "--duration", "4",
                "--json"])
    cap = capsys.readouterr()
    out = json.loads(cap.out[cap.out.index("{"):])
    assert code == 7, cap.err
    assert out["verdict"]["max_rmse_m"] == 0.10 and out["verdict"]["passed"] is False
    assert max(out["rmse_m"]["x"], out["rmse_m"]["y"]) > 0.10
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "--max-rmse bar of 100 mm" in err[0]
