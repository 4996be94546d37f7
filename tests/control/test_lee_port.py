"""The Lee port (:mod:`cfrl.control.lee` with the force/torque power distribution) held to the
firmware's C.

The expectation is the C's own output: ``tests/control/data/lee_c_outputs.json`` holds what
``controller_lee.c`` + ``power_distribution_quadrotor.c`` (compiled by
``bench/lee_crosscheck.py --fixture``) gave on two chained scenarios — every setpoint kind,
STOP/restarts, default and changed parameters — every 19th tick.  The port replays the same
chains and must land within the bench's tolerance (1 motor PWM count per torque, 1e-5 of the
thrust, 2 counts per motor).  Where gcc and the firmware mirror are at hand, a short chain is
also compiled and compared live.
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

import lee_crosscheck as xc  # noqa: E402
from crosscheck_common import compare_outputs  # noqa: E402

from cfrl.control.lee import LeeParams  # noqa: E402

FIXTURE = Path(__file__).parent / "data" / "lee_c_outputs.json"
MIRROR = Path("/work/.mirror/bitcraze+crazyflie-firmware/repo")


def _params(extra: dict | None) -> LeeParams:
    return dataclasses.replace(LeeParams(), **(extra or {}))


def _check(rows: list, py: np.ndarray, c: np.ndarray) -> dict:
    r = compare_outputs(rows, xc.in_counts(py), xc.in_counts(c), xc.TOLERANCE)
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
        rows = xc.lee_rows(ticks, seed)
        py = xc.run_python(rows, _params(params))[::every]
        c = np.array(rec["c"])
        assert c.shape == py.shape
        r = _check(rows[::every], py, c)
        # the chain flies: thrust on most kept ticks, motors off on the stops
        assert r["ticks_thrust_positive"] > len(c) // 3
        assert (c[:, 4:] == 0).all(axis=1).any()


def test_port_matches_the_c_compiled_here_when_available() -> None:
    # the live check needs gcc and the firmware mirror; the recorded fixture above holds the
    # port to the C everywhere else
    if shutil.which("gcc") is None or not MIRROR.exists():
        return
    try:
        exe = xc.build(MIRROR, Path(tempfile.mkdtemp(prefix="leexc-")), xc.FILES, xc.SOURCES,
                       xc.HARNESS, xc.DEFINES)
    except subprocess.CalledProcessError:
        return  # a mirror without the file (an older release)
    for seed, params in ((21, None), (22, xc.OTHER_PARAMS)):
        rows = xc.lee_rows(1500, seed)
        p = _params(params)
        c = xc.run_c(exe, rows, xc.param_argv(p) if params else [])
        _check(rows, xc.run_python(rows, p), c)


def test_force_torque_distribution_by_hand() -> None:
    # power_distribution_quadrotor.c powerDistributionForceTorque: per motor
    # F/4 ∓ τx/(4·arm/√2) ∓ τy/(4·arm/√2) ∓ τz/(4·THRUST2TORQUE), floored at 0, × 65535/0.12
    from cfrl.control.power import power_distribution_force_torque as pd

    # hover of 29 g: 0.284490 N / 4 = 0.0711225 N per motor → 38841.9 → 38841
    assert pd(0.28449, 0.0, 0.0, 0.0) == (38841.0,) * 4
    # a roll torque of 1e-4 N·m: 1e-4 / (4·0.046·0.7071) = 7.686e-4 N → ±419.7 counts;
    # motors 1, 2 (-x side, m1 = T - r - p - y, m2 = T - r + p + y) lower, 3, 4 higher
    m = pd(0.28449, 1e-4, 0.0, 0.0)
    assert m[0] == m[1] == 38422.0 and m[2] == m[3] == 39261.0
    # a yaw torque: 1e-5 / (4·0.0069929) = 3.575e-4 N → 195.2 counts; m1, m3 lower
    m = pd(0.28449, 0.0, 0.0, 1e-5)
    assert m[0] == m[2] == 38646.0 and m[1] == m[3] == 39037.0
    # a negative motor force is floored at 0; above 65535 all four drop by the excess
    assert pd(0.0, 1e-3, 0.0, 0.0)[:2] == (0.0, 0.0)
    m = pd(0.6, 0.0, 0.0, 0.0)  # 0.15 N per motor = 81918.75 counts → capped at 65535
    assert m == (65535.0,) * 4
