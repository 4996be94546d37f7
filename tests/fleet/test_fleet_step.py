"""``cfrl fleet fly step`` through cflib on in-process fleets of simulated Crazyflies (fleet
files of ``sim://`` URIs in one world, as tests/fleet/test_fleet_fly.py builds them).

Each drone is judged on its own clock against the firmware Mellinger's altitude loop worked by
hand (tests/physics_kit.py, as tests/services/test_flight.py judges ``cfrl fly step``); where
it flew and ended is the simulator's truth in the shared world."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.control.gains import FIRMWARE_DEFAULTS as G
from cfrl.model import DEFAULT_MODEL
from cfrl.services.fleet_flight import fleet_fly_step
from cfrl.sim import world as worlds
from cfrl.telemetry import read_flight
from tests.fleet.test_fleet_fly import Place, env, fleet_file, truth  # noqa: F401 - env: fixture

STEP = ["--axis", "z", "--size", "0.5", "--settle", "1", "--duration", "3"]


def _bounds() -> dict:
    from physics_kit import linear_z_step

    return linear_z_step(G.kp_z, G.kd_z, DEFAULT_MODEL.mass)


def _judged_as_fly_step(m: dict, lin: dict, what: object) -> None:
    # tests/services/test_flight.py's bounds for cfrl fly step's 0.5 m z step: the linear
    # altitude loop's rise is a lower bound (thrust saturation only slows it), 30 % above it
    # and 8 % overshoot allowed for the streamed, shaped setpoints and the Lighthouse noise
    assert lin["rise_time_s"] - 0.02 <= m["rise_time_s"] <= 1.3 * lin["rise_time_s"], (what, m)
    assert m["overshoot"] < 0.08 and m["peak"] == pytest.approx(1.0, abs=0.08), (what, m)


@pytest.mark.timeout(150)
def test_a_one_drone_fleet_flies_the_step_where_it_stands(env: Path, capsys: pytest.CaptureFixture) -> None:  # noqa: F811
    path, world = fleet_file(env, [Place("cf1", (0.5, 0.3))])
    log_path = env / "step.mcap"
    try:
        capsys.readouterr()
        code = run(["fleet", "fly", "step", "--fleet", str(path), *STEP, "--json", "--log", str(log_path)])
        cap = capsys.readouterr()
        assert code == 0, cap.err
        out = json.loads(cap.out)
        assert out["command"] == "fleet fly step" and out["failure"] is None
        (row,) = out["drones"]
        assert row["ok"] and row["clock"] == "drone" and row["axis"] == "z" and row["size_m"] == 0.5
        # Lighthouse: a world-frame estimate, so the step is moved onto where the drone stands
        assert row["step_start"] == [0.5, 0.3, 0.5]
        lin = _bounds()
        _judged_as_fly_step(row, lin, "estimate")
        _judged_as_fly_step(row["truth"], lin, "truth")
        assert set(row["rmse_m"]) == {"x", "y", "z"}
        # cfrl fly step's verdict: it reached its 0.5 m step and ended within 5 cm of it
        assert row["verdict"]["passed"] and row["verdict"]["hold_m"] == pytest.approx(0.05)
        assert abs(row["final_error_m"]) < 0.05
        # the truth: it landed where it took off, in the world
        pos = next(iter(truth(world).values()))
        assert np.hypot(pos[0] - 0.5, pos[1] - 0.3) < 0.05 and pos[2] < 0.05, pos
        # one fleet MCAP with the drone under its prefix, its step about its own place
        log = read_flight(log_path, drone="cf1")
        assert log.complete and log.info["trajectory"] == "step"
        assert {e.phase for e in log.events} >= {"start_line", "trajectory_start", "landed"}
        assert np.abs(np.median(log.reference.pos[:, :2], axis=0) - [0.5, 0.3]).max() < 0.01
        result = log.metadata["cfrl.result"]
        assert float(result["rise_time_s"]) == pytest.approx(row["rise_time_s"], rel=1e-5)
    finally:
        worlds.forget(world)


def test_the_step_is_refused_before_any_link(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    p = tmp_path / "close.yaml"
    p.write_text("drones:\n  - {name: a, uri: 'udp://127.0.0.1:9', initial_position: [0, 0, 0]}\n"
                 "  - {name: b, uri: 'udp://127.0.0.1:8', initial_position: [0.1, 0, 0]}\n")
    # unreachable URIs: a link attempt would be exit 4
    assert run(["fleet", "fly", "step", "--fleet", str(p)]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a and b would be 0.100 m apart standing at their initial positions" in err[0]
    for args, says in ((["--axis", "w"], "axis must be x, y or z"),
                       (["--size", "0"], "step size must be non-zero"),
                       (["--size", "-0.4"], "below 0.2 m"),
                       (["--axis", "x", "--size", "1.0", "--min-separation", "0"], "geofence"),
                       (["--on-abort", "maybe"], "--on-abort"),
                       (["--deck", "none"], "deck must be one of")):
        far = p.read_text().replace("[0.1, 0, 0]", "[1.0, 0, 0]")
        (tmp_path / "far.yaml").write_text(far)
        assert run(["fleet", "fly", "step", "--fleet", str(tmp_path / "far.yaml"), *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], (args, err)


# slow (run by hand: `pytest -m slow -k two_drones_step`): two simulated drones in one process
# do not keep real time on 2 cores (bench/results/fleet_scale.json), as for the fleet's helix
@pytest.mark.slow
@pytest.mark.timeout(150)
def test_two_drones_step_together_and_each_is_judged_on_its_own_clock(env: Path) -> None:  # noqa: F811
    path, world = fleet_file(env, [Place("cf1", (0.0, 0.0)), Place("cf2", (1.0, 0.0))])
    try:
        out = fleet_fly_step(path, axis="z", size=0.5, settle_s=1.0, duration=3.0, log=env / "step2.mcap")
        assert out["failure"] is None, out["failure"]
        rows = {r["name"]: r for r in out["drones"]}
        assert rows["cf1"]["step_start"] == [0.0, 0.0, 0.5] and rows["cf2"]["step_start"] == [1.0, 0.0, 0.5]
        lin = _bounds()
        for name, r in rows.items():
            assert r["clock"] == "drone", name
            # what the drone's own clock skipped is in the message: a starved host shows there
            _judged_as_fly_step(r, lin, (name, r["sim_realtime"]))
            _judged_as_fly_step(r["truth"], lin, (name, "truth", r["sim_realtime"]))
        assert out["start_skew_s"] is not None and out["start_skew_s"] >= 0.0
        assert out["planned_closest_m"] == pytest.approx(1.0)
        for pos in truth(world).values():
            assert pos[2] < 0.05, pos
        for name in ("cf1", "cf2"):
            assert read_flight(env / "step2.mcap", drone=name).info["trajectory"] == "step"
    finally:
        worlds.forget(world)
