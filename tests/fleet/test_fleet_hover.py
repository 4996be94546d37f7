"""``cfrl fleet hover --policy`` through cflib on in-process fleets of simulated Crazyflies (as
tests/fleet/test_fleet_fly.py builds them), with the shipped hover policy v1.

What the drones did is the simulator's truth in the shared world and each drone's own record;
the bars are tests/cli/test_shipped_artifacts.py's for ``cfrl hover --policy v1`` on one drone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.rl.hover.policy import load_any_policy
from cfrl.services.fleet_hover import fleet_hover
from cfrl.sim import world as worlds
from cfrl.telemetry import read_flight
from tests.fleet.test_fleet_fly import Place, env, fleet_file, truth  # noqa: F401 - env: fixture

TOLERANCE_M = 0.1
"""cfrl hover --policy v1's verdict bar in tests/cli/test_shipped_artifacts.py: a closed-loop
action ends within two reach tolerances (2 cm each) of its fixed point, plus the Mellinger's
hover error; measured 3.2 cm on one drone."""


def _check_row(row: dict, target: np.ndarray, where: list[float], what: object) -> None:
    assert row["ok"] and row["verdict"]["passed"], (what, row)
    assert row["target"] == pytest.approx(list(target)), (what, row["target"])
    assert row["truth_final_distance_m"] < TOLERANCE_M, (what, row)
    # the simulated Lighthouse estimate: 1.5 mm noise per axis, 3σ·√3 ≈ 8 mm between the
    # distance by estimate and by truth (as for one drone)
    assert abs(row["final_distance_m"] - row["truth_final_distance_m"]) < 0.008, (what, row)
    # it landed under its own target, in the world
    off = np.hypot(where[0] - target[0], where[1] - target[1])
    assert off < TOLERANCE_M and where[2] < 0.05, (what, where)


@pytest.mark.timeout(150)
def test_a_one_drone_fleet_hovers_at_the_policys_target_moved_to_where_it_stands(
        env: Path, capsys: pytest.CaptureFixture) -> None:  # noqa: F811
    path, world = fleet_file(env, [Place("cf1", (0.5, 0.3))])
    log_path = env / "hover.mcap"
    pol = load_any_policy("v1")
    try:
        capsys.readouterr()
        code = run(["fleet", "hover", "--fleet", str(path), "--policy", "v1", "--tolerance", str(TOLERANCE_M),
                    "--json", "--log", str(log_path)])
        cap = capsys.readouterr()
        assert code == 0, cap.err
        out = json.loads(cap.out)
        assert out["command"] == "fleet hover" and out["policy"] == "hover/v1" and out["failure"] is None
        (row,) = out["drones"]
        _check_row(row, np.asarray(pol.target) + [0.5, 0.3, 0.0], next(iter(truth(world).values())), "cf1")
        log = read_flight(log_path, drone="cf1")
        assert log.complete and log.info["trajectory"] == "hover" and log.info["policy_id"] == "hover/v1"
        assert {e.phase for e in log.events} >= {"start_line", "trajectory_start", "landed"}
        assert "cf1/policy_manifest.json" in log.attachments or "policy_manifest.json" in log.attachments
    finally:
        worlds.forget(world)


def test_fleet_hover_refusals_come_before_any_link(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    p = tmp_path / "f.yaml"
    p.write_text("drones:\n  - {name: a, uri: 'udp://127.0.0.1:9', initial_position: [0, 0, 0]}\n"
                 "  - {name: b, uri: 'udp://127.0.0.1:8', initial_position: [0.2, 0, 0]}\n")
    # unreachable URIs: a link attempt would be exit 4
    assert run(["fleet", "hover", "--fleet", str(p), "--policy", "v1"]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a and b would be 0.200 m apart standing" in err[0], err
    for args, says in ((["--policy", "v5"], "low-level"),
                       (["--policy", "v1", "--target", "0", "0", "0.1"], "at least 0.2 m"),
                       (["--policy", "v1", "--tolerance", "-1"], "--tolerance"),
                       (["--policy", "v1", "--duration", "0.5"], "--duration"),
                       (["--policy", "v1", "--deck", "none"], "deck must be one of")):
        assert run(["fleet", "hover", "--fleet", str(p), *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], (args, err)


# slow (run by hand: `pytest -m slow -k two_drones_hover`): two simulated drones in one process
# do not keep real time on 2 cores (bench/results/fleet_scale.json)
@pytest.mark.slow
@pytest.mark.timeout(150)
def test_two_drones_hover_together_each_at_its_own_target(env: Path) -> None:  # noqa: F811
    path, world = fleet_file(env, [Place("cf1", (0.0, 0.0)), Place("cf2", (1.0, 0.0))])
    pol = load_any_policy("v1")
    try:
        out = fleet_hover(path, policy="v1", tolerance=TOLERANCE_M, log=env / "hover2.mcap")
        assert out["failure"] is None, out["failure"]
        where = truth(world)
        for i, r in enumerate(out["drones"]):  # fleet_file gives drone i the seed i + 1
            pos = next(p for n, p in where.items() if f"seed={i + 1}&" in n)
            target = np.asarray(pol.target) + [r["initial_position"][0], 0.0, 0.0]
            _check_row(r, target, pos, (r["name"], r["sim_realtime"]))
        assert out["start_skew_s"] is not None and out["start_skew_s"] >= 0.0
    finally:
        worlds.forget(world)
