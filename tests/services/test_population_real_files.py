"""``cfrl gains check --real-errors --flight PATH``: the lab's own flights as the source of the
real estimate errors, each recorded by file name and sha256."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.errors import ConfigError
from cfrl.realdata import SHORT_NAMES, shared_flight
from cfrl.services.population_real import FLIGHTS, real_estimate_errors


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_default_records_the_shared_flights_by_file_name_and_sha256():
    errors, origin, used = real_estimate_errors(7, seed=0)
    files = [shared_flight(SHORT_NAMES[s]) for s in FLIGHTS]
    assert used == [{"flight": s, "file": p.name, "sha256": _sha(p)}
                    for s, p in zip(FLIGHTS, files, strict=True)]
    errors(50, 0.001)
    # member i flies flight i mod 5 (member 0 none), each recorded with its file and sha256
    assert [(o["member"], o["flight"], o["file"], o["sha256"]) for o in origin] == \
        [(i, FLIGHTS[i % 5], files[i % 5].name, _sha(files[i % 5])) for i in range(1, 7)]


def test_a_flight_given_by_path_replaces_the_shared_ones(tmp_path):
    # the shared helix, copied under another name: every member flies it, and member 1 (the
    # helix by default too, first draw of the same seed) flies the very same error
    src = shared_flight("helix")
    lab = tmp_path / "lab_flight.csv"
    shutil.copyfile(src, lab)
    mine, origin, used = real_estimate_errors(4, seed=3, flights=[lab])
    shared, _, _ = real_estimate_errors(4, seed=3)
    assert used == [{"flight": "lab_flight.csv", "file": "lab_flight.csv", "sha256": _sha(src)}]
    pe, ve, ae = mine(200, 0.001)
    spe, sve, sae = shared(200, 0.001)
    assert [o["file"] for o in origin] == ["lab_flight.csv"] * 3
    assert np.any(pe[:, 1] != 0.0)
    for a, b in ((pe, spe), (ve, sve), (ae, sae)):
        assert np.array_equal(a[:, [1, 5]], b[:, [1, 5]])  # member 1 in both copies
        assert not np.array_equal(a[:, [2, 6]], b[:, [2, 6]])  # member 2: circle_fast by default


def test_gains_check_takes_a_flight_file_and_records_its_name_and_sha256(capsys):
    path = shared_flight("trefoil")
    args = ["gains", "check", "v3", "--model", "nanobench-cf21-fwcal", "--members", "3",
            "--real-errors", "--flight", str(path)]
    assert run(args + ["--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    rec = {"flight": path.name, "file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    assert s["estimate_errors"] == "real flights" and s["error_flights"] == [rec]
    assert [{k: o[k] for k in rec} for o in s["errors_from"]] == [rec, rec]
    assert run(args) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"estimate errors from {path.name} sha256 {rec['sha256']}" in text


def test_a_missing_flight_file_exits_2_with_one_line(tmp_path, capsys):
    missing = tmp_path / "no_such_flight.csv"
    assert run(["gains", "check", "v3", "--model", "nanobench-cf21-fwcal", "--members", "3",
                "--real-errors", "--flight", str(missing)]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0] and "no such file" in lines[0]
    assert cap.out == ""


def test_a_file_that_is_not_a_nanobench_flight_is_a_config_error_naming_it(tmp_path):
    bad = tmp_path / "notes.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match=r"notes\.csv.*not a NanoBench flight"):
        real_estimate_errors(3, 0, flights=[bad])
    # a NanoBench flight without the onboard estimate has no estimate error to lend
    src = shared_flight("helix")
    lines = src.read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, h in enumerate(header) if not h.startswith("est_stateEstimate_")]
    noest = tmp_path / "no_estimate.csv"
    noest.write_text("\n".join(",".join(r.split(",")[i] for i in keep) for r in lines) + "\n")
    with pytest.raises(ConfigError, match=r"no_estimate\.csv.*estimate error needs"):
        real_estimate_errors(3, 0, flights=[noest])


def test_flight_without_real_errors_is_refused(capsys):
    assert run(["gains", "check", "v3", "--model", "nanobench-cf21-fwcal", "--members", "3",
                "--flight", str(shared_flight("helix"))]) == 2
    assert "pass --real-errors too" in capsys.readouterr().err
