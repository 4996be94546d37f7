"""A sim:// flight with the live view on is watched by a real Foxglove WebSocket client.

The client receives ``/cf/pose`` while the drone flies, decodes it against the schema the server
advertised, and every pose it got is one the MCAP log of the same flight holds (same log time,
same values): the viewer sees exactly what is recorded.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from cfrl.errors import CfrlError
from cfrl.telemetry import schemas as S

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from live_client import connect_when_up, free_port  # noqa: E402

from cfrl.services.fly import fly_step  # noqa: E402


@pytest.mark.timeout(150)
def test_a_viewer_watches_a_sim_flight_as_it_is_logged(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "none.toml"))
    (tmp_path / "none.toml").write_text("")
    port, log = free_port(), tmp_path / "f.mcap"
    out: dict = {}

    def flight() -> None:
        try:
            out["res"] = fly_step(axis="z", size=0.2, settle_s=0.5, duration=1.5, log=log, live=port)
        except CfrlError as exc:
            # On a host too loaded for real time the step is judged "too sparse" after landing;
            # the flight was still flown, streamed and logged, which is what is tested here.
            out["verdict"] = str(exc)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test thread
            out["error"] = exc

    th = threading.Thread(target=flight, daemon=True)
    th.start()
    # the server starts before the drone connects
    client = connect_when_up(port, {S.TOPIC_POSE}, "the live view", tries=200)
    try:
        th.join(120)
        assert not th.is_alive()
    finally:
        client.__exit__(None, None, None)
    if "error" in out:
        raise out["error"]
    if "res" in out:
        assert out["res"].summary["live"] == f"ws://127.0.0.1:{port}"
    got = [(t, m) for topic, t, m in client.messages if topic == S.TOPIC_POSE]
    schema = json.loads(client.advertised[S.TOPIC_POSE]["schema"])
    with open(log, "rb") as f:
        logged = {m.log_time: json.loads(m.data)
                  for _, _, m in make_reader(f).iter_messages(topics=[S.TOPIC_POSE])}
    # The flight streams ~100 Hz poses for several seconds; the viewer joined before takeoff.
    assert len(got) > 100, (len(got), out.get("verdict"))
    for t, m in got:
        jsonschema.Draft202012Validator(schema).validate(m)
        assert logged[t] == m
    # The drone climbed by the step: the viewer saw it happen.
    zs = [m["pose"]["position"]["z"] for _, m in got]
    assert max(zs) - min(zs) > 0.3


@contextmanager
def _served_live(tmp_path: Path, args: list[str], topics: set[str], udp: int) -> Iterator[dict]:
    """``cfrl sim serve --live PORT ARGS`` in a subprocess and a viewer subscribed to ``topics``:
    yields ``{"client": …}``; on the way out the server is stopped and its output is ``out``."""
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2]),
           "CFRL_SIM_EEPROM": str(tmp_path / "eeprom.json"), "CFRL_CONFIG": str(tmp_path / "none.toml")}
    (tmp_path / "none.toml").write_text("")
    proc = subprocess.Popen([sys.executable, "-m", "cfrl.cli.main", "sim", "serve", "--live", str(port),
                             "--port", str(udp), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run: dict = {"port": port}
    try:
        run["client"] = connect_when_up(port, topics, "sim serve --live")
        try:
            yield run
        finally:
            run["client"].__exit__(None, None, None)
    finally:
        proc.terminate()
        run["out"] = proc.communicate(timeout=30)[0]


@pytest.mark.timeout(90)
def test_sim_serve_live_streams_the_served_drone(tmp_path: Path) -> None:
    with _served_live(tmp_path, ["--duration", "20"], {S.TOPIC_POSE}, 19870 + os.getpid() % 9) as run:
        poses = run["client"].wait_for(S.TOPIC_POSE, 20, 30.0)
    out = run["out"]
    assert len(poses) >= 20, out
    assert f"live view: ws://127.0.0.1:{run['port']}" in out
    # The served drone sits on the floor, level, until a client flies it.
    assert all(abs(p["pose"]["position"]["z"]) < 0.05 for p in poses)


@pytest.mark.timeout(120)
def test_sim_serve_live_streams_every_drone_of_a_served_fleet(tmp_path: Path) -> None:
    # two drones served from one process, on the default 1 m grid: one viewer, both drones, each
    # under its own prefix and in its own body frame (the fleet log's layout); Lighthouse, so
    # each estimate is in the world frame (a Flow deck's starts at 0, 0 where the drone stands)
    topics = {"/cf1/pose", "/cf2/pose", "/cf1/tf", "/cf2/tf"}
    args = ["--drones", "2", "--deck", "lighthouse", "--duration", "25"]
    with _served_live(tmp_path, args, topics, 19880 + os.getpid() % 9) as run:
        client = run["client"]
        poses = {t: client.wait_for(t, 20, 40.0) for t in ("/cf1/pose", "/cf2/pose")}
        frames = {t: client.wait_for(t, 5, 20.0) for t in ("/cf1/tf", "/cf2/tf")}
    out = run["out"]
    assert not {t for t, _, _ in client.messages} - topics, "only the subscribed drone channels came"
    for topic, got in poses.items():
        assert len(got) >= 20, (topic, out)
        # each sits on the floor where the grid put it
        assert all(abs(p["pose"]["position"]["z"]) < 0.05 for p in got)
    assert {m["child_frame_id"] for m in frames["/cf1/tf"]} == {"cf1"}
    assert {m["child_frame_id"] for m in frames["/cf2/tf"]} == {"cf2"}
    # two places on the grid, a metre apart: the viewer does not see one drone twice
    a, b = (np.array([[p["pose"]["position"][k] for k in "xy"] for p in poses[t]]).mean(axis=0)
            for t in ("/cf1/pose", "/cf2/pose"))
    assert abs(np.linalg.norm(a - b) - 1.0) < 0.05, (a, b)
