"""``cfrl sim calibrate --points``: its help states the bounds the code checks, and a value out
of them is refused with one line before any work (no flight read, nothing allocated)."""

from __future__ import annotations

import json
import time

import pytest

from cfrl.cli.main import run
from cfrl.realdata import shared_flight
from cfrl.realdata.nanobench import metadata_path
from cfrl.sim.calibrate import MAX_POINTS, MIN_POINTS, PARAMS, range_warnings


def test_the_help_states_the_points_bounds(capsys):
    assert run(["sim", "calibrate", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.replace("│", " ").split())
    assert f"Grid points per parameter and round, {MIN_POINTS} to {MAX_POINTS}" in help_text


@pytest.mark.parametrize("points", [str(MIN_POINTS - 1), "0", str(MAX_POINTS + 1), "100000"])
def test_points_out_of_range_is_refused_before_any_work(points, tmp_policies, capsys):
    # the flight does not exist: the refusal is about --points, so no flight was read first
    t0 = time.monotonic()
    assert run(["sim", "calibrate", "missing.csv", "--name", "lab", "--points", points]) == 2
    took = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--points >= {MIN_POINTS} and <= {MAX_POINTS}" in err[0], err
    assert f"got {points}" in err[0] and "missing.csv" not in err[0]
    assert took < 10.0  # no 50 GB batch allocated first
    assert not (tmp_policies / "models").exists()


@pytest.mark.parametrize("points", [str(MIN_POINTS), str(MAX_POINTS)])
def test_points_at_the_bounds_pass_the_check(points, tmp_policies, capsys):
    assert run(["sim", "calibrate", "missing.csv", "--name", "lab", "--points", points]) == 2
    assert "missing.csv" in capsys.readouterr().err  # it went on to read the flight


@pytest.mark.timeout(300)
def test_calibrate_reports_the_range_warnings_of_its_fit(tmp_path, tmp_policies, capsys):
    # the circle's first 4.5 s (idle, take-off), as tests/realdata/test_cli.py fits it
    src = shared_flight("circle")
    csv = tmp_path / "takeoff.csv"
    csv.write_text("\n".join(src.read_text().splitlines()[:451]) + "\n")
    metadata_path(csv).write_bytes(metadata_path(src).read_bytes())
    assert run(["sim", "calibrate", str(csv), "--name", "warn-test", "--fit", "thrust_map_scale,drag_scale",
                "--rounds", "2", "--points", "4", "--json"]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    # this fit's drag sits inside its range, its interval up to the 3.0 bound (issue 24's case)
    hi = PARAMS["drag_scale"].hi
    assert s["values"]["drag_scale"] < hi and s["uncertainty"]["drag_scale"][1] == hi
    span = {p: (PARAMS[p].lo, PARAMS[p].hi) for p in s["params"]}
    want = range_warnings(s["values"], {p: tuple(v) for p, v in s["uncertainty"].items()}, span)
    assert s["warnings"] == want and len(want) == 1
    assert want[0].startswith("drag_scale = ") and "reaches the upper bound 3 of its range [0, 3]" in want[0]
    assert f"warning: {want[0]}" in " ".join(cap.err.split())
