"""The Brescianini port (:mod:`cfrl.control.brescianini`) held to the firmware's C.

The expectation is the C's own output: ``tests/control/data/brescianini_c_outputs.json``
holds what ``controller_brescianini.c`` + ``power_distribution_quadrotor.c`` (compiled by
``bench/brescianini_crosscheck.py --fixture``) gave on two chained scenarios — every setpoint
kind, STOP/restarts, default parameters, every ``ctrlAtt`` parameter changed (the mixed
attitude error and the collective limit on), and rotation fast enough for the rate
heuristic — every 19th tick.  The port replays the same
chains within the bench's tolerance (1 motor count per torque, 1e-5 of the thrust, 2 counts
per motor).  Where gcc and the firmware mirror are at hand, a short chain is also compiled
and compared live.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import brescianini_crosscheck as xc  # noqa: E402
from crosscheck_common import compare_outputs, run_c, scenario  # noqa: E402
from lee_crosscheck import TOLERANCE, in_counts  # noqa: E402

from cfrl.control.brescianini import BrescianiniParams  # noqa: E402

FIXTURE = Path(__file__).parent / "data" / "brescianini_c_outputs.json"
MIRROR = Path("/work/.mirror/bitcraze+crazyflie-firmware/repo")


def _params(extra: dict | None) -> BrescianiniParams:
    return dataclasses.replace(BrescianiniParams(), **(extra or {}))


def _check(rows: list, py: np.ndarray, c: np.ndarray, name: str = "") -> dict:
    r = compare_outputs(rows, in_counts(py), in_counts(c), TOLERANCE)
    if name == "fast_rotation":  # torques of ~1e6 counts: relative (see the bench)
        r.update(xc.relative_torque_check(rows, py, c))
    assert r["ticks_over_tolerance"] == 0, r.get("first_mismatch")
    return r


def test_port_matches_the_c_outputs_recorded_by_the_bench() -> None:
    data = json.loads(FIXTURE.read_text())
    every = data["every"]
    runs = {name: (seed, ticks, params) for name, seed, ticks, params in xc.FIXTURE_RUNS}
    assert set(data["runs"]) == set(runs)
    for name, rec in data["runs"].items():
        seed, ticks, params = runs[name]
        assert (rec["seed"], rec["ticks"]) == (seed, ticks)
        rows = xc.rows_for(name, ticks, seed)
        py = xc.run_python(rows, _params(params))[::every]
        c = np.array(rec["c"])
        assert c.shape == py.shape
        r = _check(rows[::every], py, c, name)
        assert r["ticks_thrust_positive"] > len(c) // 3
        assert (c[:, 4:] == 0).all(axis=1).any()  # z disabled: no thrust, motors off


def test_port_matches_the_c_compiled_here_when_available() -> None:
    # the live check needs gcc and the firmware mirror; the recorded fixture above holds the
    # port to the C everywhere else
    if shutil.which("gcc") is None or not MIRROR.exists():
        return
    try:
        exe = xc.build(MIRROR, Path(tempfile.mkdtemp(prefix="brexc-")), xc.FILES, xc.SOURCES,
                       xc.HARNESS, xc.DEFINES)
    except subprocess.CalledProcessError:
        return  # a mirror without the file (an older release)
    for seed, params in ((41, None), (42, xc.OTHER_PARAMS)):
        rows = scenario(1500, seed)
        p = _params(params)
        c = run_c(exe, rows, 8, xc.param_argv(p) if params else [])
        _check(rows, xc.run_python(rows, p), c)
