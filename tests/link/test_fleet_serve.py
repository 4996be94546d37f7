"""``cfrl sim serve --drones N``: N simulated Crazyflies from one process, each on its own UDP port
with its own EEPROM file, listed in the fleet file it writes (real cflib, a subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.crazyflie.syncLogger import SyncLogger
from test_udp_serve import probe

from cfrl.cli.main import run
from cfrl.fleet.fleetfile import load_fleet
from cfrl.link.fleet_server import eeprom_path, grid_positions

pytestmark = pytest.mark.usefixtures("cflib_drivers")


def _eeprom(path: Path, kp_xy: float) -> None:
    path.write_text(json.dumps({"format": "cfrl-sim-eeprom", "version": 1,
                                "params": {"ctrlMel.kp_xy": kp_xy}}))


def _held(uri: str) -> tuple[float, float, float]:
    """``ctrlMel.kp_xy`` and the estimated x, y (m) of the drone at ``uri``."""
    with SyncCrazyflie(uri) as scf:
        kp = float(scf.cf.param.get_value("ctrlMel.kp_xy"))
        lc = LogConfig("est", period_in_ms=100)
        lc.add_variable("stateEstimate.x", "float")
        lc.add_variable("stateEstimate.y", "float")
        with SyncLogger(scf, lc) as logger:
            for n, (_, data, _) in enumerate(logger):
                if n == 3:
                    return kp, data["stateEstimate.x"], data["stateEstimate.y"]
    raise AssertionError("no log data")


@pytest.mark.timeout(180)
@pytest.mark.parametrize("clock,processes", [("threads", 1), ("shared", 1), ("threads", 2)])
def test_two_drones_answer_on_two_ports_with_their_own_eeproms(tmp_path: Path, clock: str,
                                                               processes: int) -> None:
    base = tmp_path / "eeprom.json"
    # each drone's EEPROM file is its own: a different gain stored in each
    for i, kp in enumerate((0.61, 0.72)):
        _eeprom(eeprom_path(base, i, 2), kp)
    fleet_file = tmp_path / "crazyflies.yaml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cfrl.cli.main", "sim", "serve", "--drones", "2", "--spacing", "0.8",
         "--port", "0", "--deck", "lighthouse", "--eeprom", str(base), "--fleet-file", str(fleet_file),
         "--clock", clock, "--processes", str(processes), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0  # generous: imports on a loaded machine
        while not fleet_file.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "cfrl sim serve --drones 2 wrote no fleet file"
            time.sleep(0.1)
        fleet = load_fleet(fleet_file)
        assert fleet.form == "crazyswarm2" and [d.name for d in fleet.drones] == ["cf1", "cf2"]
        assert [d.initial_position for d in fleet.drones] == [(0.0, 0.0, 0.0), (0.8, 0.0, 0.0)]
        assert all(d.enabled and d.type for d in fleet.drones)
        ports = [int(d.uri.rsplit(":", 1)[1]) for d in fleet.drones]
        assert len(set(ports)) == 2 and all(probe(p) == b"\xff" for p in ports)
        held = [_held(d.uri) for d in fleet.drones]
        assert [h[0] for h in held] == [pytest.approx(0.61), pytest.approx(0.72)]
        # the Lighthouse deck's estimate is in the world frame: each where the grid put it
        for h, (x, y) in zip(held, grid_positions(2, 0.8), strict=True):
            assert h[1:] == pytest.approx((x, y), abs=0.01)
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err.decode()
    summary = json.loads(out)
    assert [d["uri"] for d in summary["drones"]] == [d.uri for d in fleet.drones]
    assert [d["eeprom"] for d in summary["drones"]] == [str(eeprom_path(base, i, 2)) for i in range(2)]
    assert all({"late_ms", "skipped_ms"} <= set(d["realtime"]) for d in summary["drones"])
    # both on the floor all along, 0.8 m apart (with two processes: one drone in each, their
    # positions shared through shared memory)
    assert summary["closest"]["distance_m"] == pytest.approx(0.8, abs=2e-3)
    assert sorted(summary["closest"]["pair"]) == ["cf1", "cf2"]
    assert summary["clock"] == clock and all(d["onboard_ms"] > 1000 for d in summary["drones"])
    assert summary.get("processes", 1) == processes


@pytest.mark.parametrize("argv,words", [
    (["--drones", "0"], "--drones 0"),
    (["--drones", "65"], "--drones 65"),
    (["--drones", "3", "--port", "65534"], "pass 65535"),
    (["--drones", "2", "--spacing", "0"], "--spacing"),
    (["--drones", "2", "--spacing", "nan"], "--spacing"),
    (["--drones", "4", "--spacing", "2000"], "beyond"),
    (["--drones", "2", "--clock", "fast"], "--clock"),
    (["--drones", "2", "--processes", "3"], "--processes 3"),
    (["--drones", "2", "--processes", "0"], "--processes 0"),
    (["--drones", "2", "--processes", "2", "--live", "8799"], "--live"),
], ids=["none", "too-many", "ports", "spacing-0", "spacing-nan", "too-far", "clock", "processes-3",
        "processes-0", "processes-live"])
def test_a_bad_fleet_is_one_line_and_exit_2(argv: list[str], words: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    capsys.readouterr()
    fleet_file = tmp_path / "crazyflies.yaml"
    rc = run(["sim", "serve", "--duration", "1", "--fleet-file", str(fleet_file), *argv])
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], err
    assert not out.strip() and not fleet_file.exists()


@pytest.mark.timeout(180)
def test_a_worker_killed_with_its_process_group_does_not_hang_the_stop(tmp_path: Path) -> None:
    # `timeout` or a service manager sends SIGTERM to the whole group: a worker dies while it
    # waits to be stopped; the parent must still stop (and say what the living worker served)
    import os
    import signal
    import threading

    from cfrl.firmware.options import SimOptions
    from cfrl.link.fleet_processes import ProcessFleet

    fleet = ProcessFleet(SimOptions(eeprom=tmp_path / "e.json", deck="lighthouse"), 2, 2, port=0).start()
    victim = fleet._procs[1]
    os.kill(victim.pid, signal.SIGTERM)
    victim.join(30)
    assert victim.exitcode is not None  # it died, as a worker of a killed group does
    done = threading.Event()
    threading.Thread(target=lambda: (fleet.stop(), done.set()), daemon=True).start()
    assert done.wait(120), "stop() hung on the dead worker"
    # the dead worker's drone is not reported as if it had been stopped
    assert "cf2" not in [r["name"] for r in fleet.summary(1.0)["drones"]]
