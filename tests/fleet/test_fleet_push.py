"""``cfrl fleet params push`` and ``cfrl fleet status`` through cflib on three simulated
Crazyflies served over UDP from one fleet server (``cfrl sim serve --drones 3``'s, with the fleet
file it writes; drones that outlive a link, so what they hold after a push can be read again):
all or none."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.errors import FlightError, LinkError
from cfrl.firmware.options import SimOptions
from cfrl.flight import params as fparams
from cfrl.flight.connection import connected
from cfrl.link.fleet_server import FleetServer
from cfrl.rl.common.registry import load_version_gains, resolve
from cfrl.services.fleet import fleet_push, fleet_status
from cfrl.services.sim_serve import write_fleet_file

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def fleet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Path, list[str]]]:
    monkeypatch.setenv("CFRL_POLICIES", str(REPO / "policies"))
    server = FleetServer(SimOptions(backend="numpy", eeprom=tmp_path / "e.json"), 3, port=0).start()
    try:
        path = write_fleet_file(server, tmp_path / "crazyflies.yaml")
        yield path, [d.uri for d in server.drones]
    finally:
        server.stop()


def _holds(uri: str) -> dict[str, float]:
    with connected(uri) as drone:
        return fparams.pull(drone)


def _as_stored(values: dict[str, float]) -> dict[str, float]:
    return {k: float(np.float32(v)) for k, v in values.items()}


@pytest.mark.timeout(180)
def test_a_push_verifies_on_every_drone_and_status_names_the_set(fleet: tuple[Path, list[str]]) -> None:
    path, uris = fleet
    before = fleet_status(path)
    assert [(r["name"], r["ok"], r["gains"], r["selftest_passed"]) for r in before["drones"]] == [
        ("cf1", True, "firmware", True), ("cf2", True, "firmware", True), ("cf3", True, "firmware", True)]
    out = fleet_push("v1", path)
    assert [(d["name"], d["verified"]) for d in out["drones"]] == [(f"cf{i}", True) for i in (1, 2, 3)]
    want = _as_stored(load_version_gains(resolve("gains", "v1")).to_params())
    for uri in uris:  # read again on a fresh link: what each drone holds now
        held = _holds(uri)
        assert {k: float(np.float32(held[k])) for k in want} == want
    assert {r["gains"] for r in fleet_status(path)["drones"]} == {"gains/v1"}


@pytest.mark.timeout(180)
def test_one_failed_drone_leaves_every_drone_on_its_previous_gains(fleet: tuple[Path, list[str]],
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    path, uris = fleet
    real_push = fparams.push

    def push(drone, *a, **k):  # noqa: ANN001, ANN002, ANN003 - cflib's Drone
        if drone.uri == uris[2]:
            raise FlightError(f"the drone echoed ctrlMel.kp_xy = 0.0 after a write of 0.5 ({drone.uri})")
        return real_push(drone, *a, **k)

    monkeypatch.setattr(fparams, "push", push)
    with pytest.raises(FlightError) as exc:
        fleet_push("v1", path)
    msg = str(exc.value)
    assert "\n" not in msg and "failed on cf3" in msg and "restored cf1, cf2" in msg, msg
    want = _as_stored(FIRMWARE_DEFAULTS.to_params())
    for uri in uris:
        held = _holds(uri)
        assert {k: float(np.float32(held[k])) for k in want} == want, uri


@pytest.mark.timeout(180)
def test_an_unreachable_drone_means_nothing_is_written(fleet: tuple[Path, list[str]], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    path, uris = fleet
    # a fourth drone on a port nobody serves
    path.write_text(path.read_text().replace("robot_types:", "  cf4:\n    uri: udp://127.0.0.1:9\n"
                                                             "robot_types:"))
    with pytest.raises(LinkError, match="nothing written; cannot reach cf4"):
        fleet_push("v1", path)
    want = _as_stored(FIRMWARE_DEFAULTS.to_params())
    held = _holds(uris[0])
    assert {k: float(np.float32(held[k])) for k in want} == want
    # the CLI: the table, then one line and exit 4 for the unreachable drone
    assert run(["fleet", "status", "--fleet", str(path)]) == 4
    cap = capsys.readouterr()
    last = cap.err.strip().splitlines()[-1]
    assert "cf4" in cap.out and last.startswith("error: 1 of 4 drones unreachable: cf4"), last
