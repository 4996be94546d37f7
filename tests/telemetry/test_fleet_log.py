"""One MCAP for a fleet: drone recorders sharing one writer from their own threads, each drone's
channels under its prefix, and each drone read back alone."""

from __future__ import annotations

import json
import threading
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from cfrl.errors import ConfigError, LogFileError
from cfrl.telemetry import FlightRecorder, read_flight
from cfrl.telemetry.fleet_log import FLEET_METADATA, FleetLogWriter, drone_token, map_topic, unmap_topic

T0 = 1_700_000_000.0
N = 400
"""State samples per drone: enough writes that the threads interleave inside chunks."""


def _fly(rec: FlightRecorder, k0: int, x: float) -> None:
    rec.event("trajectory_start", host_t=T0)
    for k in range(N):
        t = T0 + 0.01 * k
        rec.reference(0.01 * k, (x, 0.0, 0.5), (0.0, 0.0, 0.0), host_t=t)
        rec.state((x, 0.001 * (k0 + k), 0.5), (0, 0, 0), (0, 0, 0), host_t=t, onboard_ms=10 * k)
        rec.log_block("stab", {"stabilizer.roll": 0.1 * k}, host_t=t, onboard_ms=10 * k)
    rec.message("info", "done", host_t=T0 + 0.01 * N)
    rec.event("trajectory_end", host_t=T0 + 0.01 * N)
    rec.add_metadata("cfrl.result", {"rmse_x_m": f"{x:g}"})


def _fleet_log(path: Path, names: list[str]) -> None:
    with FleetLogWriter(path, {"command": "cfrl fleet fly helix"}, {"crazyflies.yaml": b"robots: {}\n"},
                        drones=names) as w:
        threads = []
        for i, name in enumerate(names):
            def body(i: int = i, name: str = name) -> None:
                with w.drone(name, {"trajectory": "helix", "uri": f"sim://{i}"},
                             {"gains.json": b'{"i": %d}' % i}) as rec:
                    _fly(rec, 1000 * i, float(i))
            threads.append(threading.Thread(target=body))
        for th in threads:
            th.start()
        for th in threads:
            th.join()


def test_drone_tokens_are_topic_safe_and_the_mapping_goes_both_ways() -> None:
    assert drone_token("cf-1 a") == "cf_1_a"
    for topic in ("/cf/state", "/tf", "/log", "/cf/log/stab", "/cf/events"):
        assert unmap_topic(map_topic(topic, "cf1"), "cf1") == topic
    assert map_topic("/cf/pose", "cf1") == "/cf1/pose" and map_topic("/tf", "cf1") == "/cf1/tf"
    assert unmap_topic("/cf2/pose", "cf1") is None
    with pytest.raises(ConfigError, match="share the log prefix"):
        FleetLogWriter(None, drones=["cf-1", "cf_1"])


def test_concurrent_drone_recorders_make_one_valid_file_every_message_counted(tmp_path: Path) -> None:
    path = tmp_path / "fleet.mcap"
    names = ["cf1", "cf2", "cf3", "cf4"]
    _fleet_log(path, names)
    # the official reader, through the summary and indexes
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        by_topic: Counter[str] = Counter()
        seqs: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages():
            by_topic[channel.topic] += 1
            seqs.setdefault(channel.topic, []).append(message.sequence)
            json.loads(message.data)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    # one channel per topic, each registered once
    topics = [c.topic for c in summary.channels.values()]
    assert len(topics) == len(set(topics))
    for name in names:
        assert by_topic[f"/{name}/state"] == N and by_topic[f"/{name}/reference"] == N
        assert by_topic[f"/{name}/log/stab"] == N
        assert by_topic[f"/{name}/pose"] == N and by_topic[f"/{name}/tf"] == N
        assert by_topic[f"/{name}/events"] == 2 and by_topic[f"/{name}/log"] == 3  # 2 phases + 1 line
        assert sorted(seqs[f"/{name}/state"]) == list(range(N))
        assert meta[f"cfrl.flight/{name}"]["drone"] == name
        assert f"{name}/gains.json" in attachments
    assert not any(t.startswith("/cf/") for t in topics) and "/tf" not in topics
    assert sum(by_topic.values()) == sum(summary.statistics.channel_message_counts.values())
    assert meta[FLEET_METADATA]["drones"] == ",".join(names)
    assert meta["cfrl.flight"]["command"] == "cfrl fleet fly helix"
    assert attachments["crazyflies.yaml"] == b"robots: {}\n"


def test_each_drone_reads_back_alone_as_its_own_flight(tmp_path: Path) -> None:
    path = tmp_path / "fleet.mcap"
    _fleet_log(path, ["cf1", "cf2"])
    for i, name in enumerate(["cf1", "cf2"]):
        log = read_flight(path, drone=name)
        assert log.complete and log.drone == name and log.drones == ["cf1", "cf2"]
        assert len(log.state) == N and len(log.reference) == N
        np.testing.assert_allclose(log.state.pos[:, 0], float(i))
        np.testing.assert_allclose(log.state.pos[:, 1], 0.001 * (1000 * i + np.arange(N)))
        assert [e.phase for e in log.events] == ["trajectory_start", "trajectory_end"]
        assert log.info["trajectory"] == "helix" and log.info["uri"] == f"sim://{i}"
        assert log.metadata["cfrl.result"]["rmse_x_m"] == f"{float(i):g}"
        assert log.attachments["gains.json"] == b'{"i": %d}' % i
        assert log.attachments["crazyflies.yaml"] == b"robots: {}\n"
        assert {c.topic for c in log.channels} >= {"/cf/state", "/tf", "/log", "/cf/log/stab"}
        assert len(log.log_blocks["stab"]) == N
    whole = read_flight(path, fleet_overview=True)
    assert whole.drones == ["cf1", "cf2"] and whole.drone is None and whole.complete
    assert whole.duration_s == pytest.approx(0.01 * N)


def test_a_fleet_log_needs_a_drone_and_an_unknown_one_is_named(tmp_path: Path) -> None:
    path = tmp_path / "fleet.mcap"
    _fleet_log(path, ["cf1", "cf2"])
    with pytest.raises(LogFileError, match=r"fleet log of 2 drones \(cf1, cf2\)"):
        read_flight(path)
    with pytest.raises(LogFileError, match=r"no drone 'cf9'; its drones: cf1, cf2"):
        read_flight(path, drone="cf9")
    single = tmp_path / "one.mcap"
    with FlightRecorder(single, {}) as rec:
        _fly(rec, 0, 0.0)
    assert read_flight(single).drones == [] and len(read_flight(single).state) == N
    with pytest.raises(LogFileError, match="single drone's log"):
        read_flight(single, drone="cf1")


def test_logs_export_takes_one_drone_of_a_fleet_log(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from cfrl.cli.main import run

    path = tmp_path / "fleet.mcap"
    _fleet_log(path, ["cf1", "cf2"])
    assert run(["logs", "export", str(path), "--csv", "--out", str(tmp_path / "csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--drone" in err[0], err
    assert run(["logs", "export", str(path), "--csv", "--drone", "cf2", "--out", str(tmp_path / "csv"),
                "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [(f["block"], f["rows"]) for f in out["files"]] == [("stab", N)]
