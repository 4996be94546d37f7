"""``cfrl sim replay`` says which window it judged: a flight that ends in the air has no
manoeuvre window, and the default ``--window manoeuvre`` then judges the whole flight with a
warning instead of silently."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.realdata import judged_window, load_flight, shared_flight
from cfrl.realdata.quality import ends_in_air, find_manoeuvre

WARNING = ("the flight ends in the air: no manoeuvre window found; judged the whole flight, "
           "take-off included (pass --window A:B)")


def _ends_in_air(tmp_path: Path, share: float = 0.6) -> Path:
    """The slow circle's first ``share`` of rows: the recording stops mid-manoeuvre."""
    lines = shared_flight("circle").read_text().splitlines()
    keep = 1 + int(share * (len(lines) - 1))
    out = tmp_path / "circle_cut.csv"
    out.write_text("\n".join(lines[:keep]) + "\n")
    return out


def test_a_flight_that_ends_in_the_air_judges_the_whole_flight_and_says_so(tmp_path):
    f = load_flight(_ends_in_air(tmp_path))
    assert ends_in_air(f) and find_manoeuvre(f.setpoint) is None
    w = judged_window(f, "manoeuvre")
    assert w.name == "flight" and w.requested == "manoeuvre" and w.warning == WARNING
    assert np.array_equal(w.mask, judged_window(f, "flight").mask)
    assert w.to_dict()["name"] == "flight" and w.to_dict()["warning"] == WARNING
    # an explicit window is judged as asked, with no warning
    part = judged_window(f, "8:12")
    assert part.name == "8:12" and part.warning is None


def test_an_ordinary_flight_judges_its_manoeuvre_without_a_warning():
    for short in ("circle", "helix", "trefoil"):
        f = load_flight(shared_flight(short))
        w = judged_window(f, "manoeuvre")
        assert not ends_in_air(f) and find_manoeuvre(f.setpoint) is not None, short
        assert w.name == "manoeuvre" and w.warning is None, short
        assert w.mask.sum() < judged_window(f, "flight").mask.sum(), short


@pytest.mark.timeout(300)
def test_sim_replay_reports_the_window_it_judged(tmp_path, capsys):
    cut = _ends_in_air(tmp_path)
    assert run(["sim", "replay", str(cut), "--fast", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["window"]["name"] == "flight" and s["window"]["requested"] == "manoeuvre"
    assert s["window"]["warning"] == WARNING and s["warnings"] == [WARNING]
    f = load_flight(cut)
    first, last = f.setpoint.window
    assert s["window"]["span_s"] == pytest.approx([f.t[first], f.t[last - 1]], abs=1e-12)
    # the text summary: the warning line, and the flight window in the title
    assert run(["sim", "replay", str(cut), "--fast"]) == 0
    cap = capsys.readouterr()
    assert f"warning: {WARNING}" in " ".join(cap.err.split())
    assert "flight window" in " ".join(cap.out.split())


@pytest.mark.timeout(300)
def test_sim_replay_of_an_ordinary_flight_has_no_window_warning(capsys):
    assert run(["sim", "replay", str(shared_flight("circle")), "--fast", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["window"]["name"] == "manoeuvre" and s["window"]["warning"] is None and s["warnings"] == []
