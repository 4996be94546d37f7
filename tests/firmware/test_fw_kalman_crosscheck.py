"""The Kalman filter port (cfrl.firmware.kalman_core, kalman_mm) held to the firmware's C.

With gcc and a crazyflie-firmware checkout (``CFRL_FIRMWARE`` or the local mirror), a short
chain of every call the estimator task makes (predictions flying and not, process noise,
position, pose, flow, ToF updates, finalisation) runs through the compiled C and the port.
Always, the port is held to the C outputs recorded by ``bench/kalman_crosscheck.py
--fixture`` (``data/kalman_c_fixture.json``), so the check needs no firmware in CI.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from kalman_chain import chain, run_port  # noqa: E402
from kalman_crosscheck import FILES, FIXTURE, HARNESS, KALMAN_STUBS, SOURCES, compare, run_c  # noqa: E402

from cfrl.firmware import kalman_core  # noqa: E402

FIRMWARE = os.environ.get("CFRL_FIRMWARE", "/work/.mirror/bitcraze+crazyflie-firmware/repo")


def _have_firmware() -> bool:
    if shutil.which("gcc") is None or shutil.which("git") is None:
        return False
    r = subprocess.run(["git", "-C", FIRMWARE, "cat-file", "-e",
                        "HEAD:src/modules/src/kalman_core/kalman_core.c"], capture_output=True)
    return r.returncode == 0


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "numpy"])
def test_port_matches_recorded_c_outputs(jit: bool, monkeypatch: pytest.MonkeyPatch):
    from cfrl.firmware import kalman_jit

    if jit and not kalman_jit.AVAILABLE:
        jit = False  # without numba the core always runs its numpy code: that is checked
    monkeypatch.setattr(kalman_core, "USE_JIT", jit)
    data = json.loads(FIXTURE.read_text())
    c = np.array(data["rows"], dtype=float)
    py = run_port(chain(data["ticks"], data["seed"]))[::data["every"]]
    assert py.shape == c.shape
    r = compare(py, c)
    assert r["ticks_over_tolerance"] == 0, r
    # the chain moved the filter: position, covariance and attitude all changed from the start
    assert np.ptp(c[:, 0:3], axis=0).max() > 0.01 and np.ptp(c[:, 13]) > 1.0


def test_port_matches_compiled_c_when_available(tmp_path):
    """Where the C can be built (gcc and a checkout), a fresh chain against it; elsewhere the
    recorded outputs above stand in for it."""
    if not _have_firmware():
        data = json.loads(FIXTURE.read_text())
        assert data["firmware"].startswith("2026.08") and len(data["rows"]) == 60
        return
    from crosscheck_common import build

    for name, text in KALMAN_STUBS.items():
        (tmp_path / name).write_text(text)
    exe = build(FIRMWARE, tmp_path, FILES, SOURCES, HARNESS)
    cmds = chain(2500, 7)
    r = compare(run_port(cmds), run_c(exe, cmds))
    assert r["ticks"] == 2500 and r["ticks_over_tolerance"] == 0, r
