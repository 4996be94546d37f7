"""`cfrl robustness` through the CLI, and `cfrl hover` against wind on the simulated
Crazyflie behind CRTP (``sim://?wind=…``)."""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from robustness_kit import write_proportional_policy

from cfrl.cli.main import run
from cfrl.telemetry import read_flight


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    root = tmp_path_factory.mktemp("robustness_cli")
    (root / "empty.toml").write_text("")
    write_proportional_policy(root / "policies", step_timeout_s=0.1)
    write_proportional_policy(root / "policies", gain=8.0, step_timeout_s=0.3)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CFRL_POLICIES", str(root / "policies"))
        mp.setenv("CFRL_SIM_EEPROM", str(root / "eeprom.json"))
        mp.setenv("CFRL_CONFIG", str(root / "empty.toml"))
        mp.delenv("CFRL_URI", raising=False)
        yield root


def _run(argv: list[str]) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = run(argv)
    return rc, out.getvalue()


def test_json_rows_and_plot(env: Path) -> None:
    png = env / "rob.png"
    rc, out = _run(["robustness", "--policy", "v1", "--policy", "v2", "--axes", "x,z",
                    "--magnitudes", "0:0.04:0.04", "--episodes", "1", "--steps", "6", "--workers", "1",
                    "--plot", str(png), "--json"])
    assert rc == 0
    s = json.loads(out)
    rows = s["results"]
    assert [(r["policy"], r["axis"], r["magnitude_n"]) for r in rows] == [
        (p, a, m) for p in ("v1", "v2") for a in ("x", "z") for m in (0.0, 0.04)]
    # the CLI prints the library's figures unchanged: the same sweep run by the job itself
    # (whose rows tests/rl/test_robustness.py works out by hand from the flown paths)
    from cfrl.services.robustness import robustness_job

    job = robustness_job(["v1", "v2"], axes="x,z", magnitudes="0:0.04:0.04", episodes=1, steps=6,
                         workers=1)
    assert rows == job.summary["results"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table_output_shows_the_json_figures(env: Path) -> None:
    argv = ["robustness", "--policy", "v1", "--axes", "xyz", "--magnitudes", "0.02",
            "--episodes", "1", "--steps", "3", "--workers", "1"]
    rc, out = _run(argv)
    assert rc == 0
    rc, js = _run([*argv, "--json"])
    (row,) = json.loads(js)["results"]
    assert "v1 reward/step" in out and "xyz" in out and "1 points in" in out
    # the table's cells are the JSON's figures at the digits shown
    assert f"{row['reward_per_step']:.4f}" in out
    assert f"{100 * row['final_distance_m']:.1f}" in out


@pytest.mark.parametrize(("argv", "message"), [
    (["--magnitudes", "0:1"], "START:STOP:STEP"),
    (["--magnitudes", "0,3"], "outside ±1 N"),
    (["--axes", "x,w"], "unknown disturbance axis"),
    (["--episodes", "0"], "--episodes"),
    (["--policy", "v9"], "no hover version v9"),
])
def test_bad_input_is_one_line_and_exit_2(env: Path, capsys: pytest.CaptureFixture, argv: list[str],
                                          message: str) -> None:
    base = ["robustness", "--policy", "v1", "--steps", "2", "--workers", "1"]
    assert run(base + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_smoke_help_has_an_example(capsys: pytest.CaptureFixture) -> None:
    assert run(["robustness", "--help"]) == 0
    assert "Example: cfrl robustness" in capsys.readouterr().out


@pytest.mark.timeout(90)
def test_hover_against_wind_behind_crtp_is_blown_downwind(env: Path) -> None:
    # 0.03 N along +x: the firmware Mellinger lags its setpoint by F/kp_xy = 7.5 cm and a
    # policy step moves the setpoint at most 5 cm upwind, so the drone settles downwind
    log = env / "wind.mcap"
    rc, out = _run(["hover", "--policy", "v2", "--deck", "lighthouse", "--duration", "3", "--json",
                    "--tolerance", "1", "--uri", "sim://?deck=lighthouse&wind=0.03,0,0", "--log", str(log)])
    assert rc == 0, out
    s = json.loads(out)
    assert s["policy"] == "hover/v2" and "wind=0.03,0,0" in s["uri"]
    f = read_flight(log)
    t = f.state.t
    hold = (t > t[-1] - 3.0) & (f.state.pos[:, 2] > 0.2)  # airborne, the policy's last seconds
    x, y = f.state.pos[hold, 0], f.state.pos[hold, 1]
    assert np.median(x) > 0.05 and np.abs(y).max() < 0.02
    assert s["max_error_m"]["x"] > 0.05 > s["max_error_m"]["y"]
