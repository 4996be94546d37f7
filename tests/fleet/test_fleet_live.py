"""``cfrl fleet fly helix --live``: a real Foxglove WebSocket client watches two simulated drones
of one fleet flight in one scene.

What the viewer gets is held against the fleet's own MCAP of the same flight: every pose it got
on a drone's prefix is a message that file holds on that prefix (same log time, same values), and
each drone's transform names its own body frame, so Foxglove's 3D panel draws both drones at
once.  Nothing here depends on how fast the host is: two drones do not keep real time on 2 cores
(bench/results/fleet_scale.json), so the flight is not judged, only watched."""

from __future__ import annotations

import json
import socket
import threading
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from cfrl.errors import ConfigError
from cfrl.services.fleet_flight import fleet_fly_helix
from cfrl.sim import world as worlds
from tests.fleet.test_fleet_fly import SHORT, Place, env, fleet_file  # noqa: F401 - env: fixture

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from tests.telemetry.live_client import connect_when_up, free_port  # noqa: E402

DRONES = ("cf1", "cf2")
TOPICS = {f"/{d}/{t}" for d in DRONES for t in ("pose", "tf")}


@pytest.mark.timeout(300)
def test_one_viewer_sees_every_drone_of_the_fleet_as_it_is_logged(env: Path) -> None:  # noqa: F811
    path, world = fleet_file(env, [Place("cf1", (0.0, 0.0)), Place("cf2", (1.0, 0.0))])
    port, log = free_port(), env / "live-fleet.mcap"
    out: dict[str, Any] = {}

    def flight() -> None:
        try:
            out["summary"] = fleet_fly_helix(path, deck="lighthouse", **SHORT, log=log, live=port)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test thread
            out["error"] = exc

    th = threading.Thread(target=flight, daemon=True)
    th.start()
    try:
        # the server starts before the first drone connects
        client = connect_when_up(port, TOPICS, "the fleet's live view")
        try:
            th.join(240)
            assert not th.is_alive()
        finally:
            client.__exit__(None, None, None)
    finally:
        worlds.forget(world)
    if "error" in out:
        raise out["error"]
    s = out["summary"]
    assert s["live"] == f"ws://127.0.0.1:{port}"
    with open(log, "rb") as f:
        logged = {(ch.topic, m.log_time): json.loads(m.data)
                  for _, ch, m in make_reader(f).iter_messages(topics=sorted(TOPICS))}
    for drone in DRONES:
        poses = [(t, m) for topic, t, m in client.messages if topic == f"/{drone}/pose"]
        # ~100 Hz poses over a take-off, a 3 s helix and a landing; the viewer joined first
        assert len(poses) > 100, (drone, len(poses), s["drones"])
        for t, m in poses:
            assert logged[(f"/{drone}/pose", t)] == m
        frames = {m["child_frame_id"] for topic, _, m in client.messages if topic == f"/{drone}/tf"}
        assert frames == {drone}
        # the viewer saw this drone climb, where it stands in the shared world
        zs = [m["pose"]["position"]["z"] for _, m in poses]
        xs = [m["pose"]["position"]["x"] for _, m in poses]
        assert max(zs) > 0.4
        start_x = 0.0 if drone == "cf1" else 1.0
        assert abs(xs[0] - start_x) < 0.1, (drone, xs[0])


def test_a_taken_live_port_is_refused_before_any_drone_links(env: Path) -> None:  # noqa: F811
    path, world = fleet_file(env, [Place("cf1", (0.0, 0.0))])
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        try:
            with pytest.raises(ConfigError, match="cannot start the live view"):
                fleet_fly_helix(path, deck="lighthouse", **SHORT, live=busy.getsockname()[1])
            # nothing flew: the drone never linked, so the world never saw it
            assert worlds.world(world).report()["drones"] == []
        finally:
            worlds.forget(world)
