"""The scripts in examples/ run as written and give the figures recorded elsewhere.

Each example is run from the repository root as a script would be (``runpy``, its ``main()``
called), and what it returns is held to a figure that does not come from the example: the
bound an existing test holds that flight to, a shipped manifest or a bench result file.  None
of them may write into the repository (their logs go to temporary folders).
"""

from __future__ import annotations

import json
import os
import runpy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache"}

HELIX_RMSE_M = 0.03
"""tests/cli/test_flight_cli.py (test_default_gain_lighthouse_helix_tracks_under_3cm): the
default-gain helix on the Lighthouse deck of ``sim://`` tracks under 3 cm on every axis, by its
estimate and by the simulator's truth."""


def _files() -> dict[str, tuple[int, int]]:
    """Every file under the repository (caches and the venv aside) with its size and mtime."""
    out = {}
    for folder, dirs, names in os.walk(REPO):
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS]
        for name in names:
            p = Path(folder) / name
            st = p.lstat()
            out[str(p.relative_to(REPO))] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture
def run_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Callable[[str], Any]:
    """``run_example("name")``: examples/name.py's ``main()`` run from the repository root, with
    no config file; fails if it wrote anything into the repository."""
    (tmp_path / "empty.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "empty.toml"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    monkeypatch.chdir(REPO)

    def run(name: str) -> Any:
        before = _files()
        result = runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name=f"example_{name}")["main"]()
        after = _files()
        changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
        assert not changed, f"examples/{name}.py wrote into the repository: {changed}"
        return result

    return run


@pytest.mark.timeout(180)
def test_fly_helix_tracks_as_the_flight_tests_require(run_example, capsys) -> None:
    rmse = run_example("fly_helix")
    for what in ("estimate", "truth"):
        for a in "xyz":
            assert 0.0 < rmse[what][a] < HELIX_RMSE_M, rmse
    out = capsys.readouterr().out
    assert f"helix RMSE (truth): x {1000 * rmse['truth']['x']:.1f} mm" in out


@pytest.mark.timeout(120)
def test_gains_on_population_gives_the_manifests_figures(run_example, capsys) -> None:
    r = run_example("gains_on_population")
    rec = json.loads((REPO / "policies/gains/v3/manifest.json").read_text())["population"]
    assert r["members"] == 5 and r["model"] == rec["model"] == "nanobench-cf21-fwcal"
    assert r["gains_sha256"] == rec["gains_sha256"] and r["seed"] == rec["seed"]
    # member 0 is the model itself, whatever the population's size: the manifest's figures
    for key in ("set_rmse_3d_m", "defaults_rmse_3d_m"):
        assert r["nominal"][key] == pytest.approx(rec["nominal"][key], rel=1e-9)
    # the five are the first five of the manifest's hundred (drawn in order from the same seed),
    # on all of which v3 beat the defaults and none was unstable
    assert rec["beats_defaults_fraction"] == 1.0 and r["beats_defaults_fraction"] == 1.0
    assert rec["set"]["unstable_fraction"] == r["set"]["unstable_fraction"] == 0.0
    assert f"on the model itself {r['nominal']['set_rmse_3d_m']:.4f} m" in capsys.readouterr().out


@pytest.mark.timeout(120)
def test_replay_real_flight_gives_the_recorded_gap(run_example, capsys) -> None:
    gap = run_example("replay_real_flight")
    result = REPO / "bench/results/sim_to_real_fwcal_esterr.json"
    want = json.loads(result.read_text())["replay"]["fast"]["circle"]
    assert gap["path_rms_3d_m"] == pytest.approx(want["path_rms_3d_m"], rel=1e-9)
    for a in "xyz":
        assert gap["sim_rmse_m"][a] / gap["real_rmse_m"][a] == pytest.approx(want["ratio"][a], rel=1e-9)
    assert f"{gap['path_rms_3d_m']:.4f} m RMS" in capsys.readouterr().out
