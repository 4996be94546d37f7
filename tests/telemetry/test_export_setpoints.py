"""`logs export --csv` writes the host's setpoints where no log block holds the controller's,
on the drone's clock, and cfclient's reader takes them as the flight's setpoint."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from cfrl.realdata.cfclient import read_cfclient
from cfrl.telemetry import FlightRecorder, export_csv, read_flight
from cfrl.telemetry.export import SETPOINT_BLOCK

T0 = 1_700_000_000.0
DELAY_S = 0.004  # link delay of each log packet: the state sample stamped k ms arrives 4 ms later


def _flight(path: Path, ctrltarget: bool = False) -> Path:
    """1 s on the ground, take-off to 0.5 m, 50 streamed setpoints, landing, stop.  The drone's
    clock reads 10 000 ms at host time T0."""
    with FlightRecorder(path, {"command": "test", "trajectory": "helix"}) as rec:
        for k in range(400):  # 100 Hz state block
            z = 0.0 if k < 100 else 0.5
            host_t = T0 + 0.01 * k + DELAY_S
            rec.state((0.25, -0.5, z), (0, 0, 0), (0, 0, 0), host_t=host_t, onboard_ms=10_000 + 10 * k)
            values = {"stateEstimate.x": 0.25, "stateEstimate.y": -0.5, "stateEstimate.z": z}
            if ctrltarget:
                values["ctrltarget.x"] = 0.25
            rec.log_block("state", values, host_t=host_t, onboard_ms=10_000 + 10 * k)
        rec.hl_command("takeoff", {"height": 0.5, "duration": 1.0, "yaw": 0.0}, host_t=T0 + 1.0)
        for j in range(50):
            rec.setpoint("position", {"x": 0.25 + 0.01 * j, "y": -0.5, "z": 0.5, "yaw": np.pi / 2},
                         host_t=T0 + 2.0 + 0.02 * j)
        rec.hl_command("land", {"height": 0.0, "duration": 1.0, "yaw": 0.0}, host_t=T0 + 3.0)
        rec.hl_command("stop", {}, host_t=T0 + 3.9)
    return path


def test_host_setpoints_are_exported_on_the_drone_s_clock_and_read_back(tmp_path: Path) -> None:
    log = read_flight(_flight(tmp_path / "f.mcap"))
    files = export_csv(log, tmp_path / "csv")
    sp_file = next(f for f in files if f.name.startswith(f"{SETPOINT_BLOCK}-"))
    with open(sp_file, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["Timestamp", "setpoint.x", "setpoint.y", "setpoint.z", "setpoint.yaw", "host_time_s"]
    body = rows[1:]
    assert len(body) == 1 + 50 + 2  # take-off, the stream, landing, stop
    # Sent at host time T0 + 1 s: 11 000 ms on the drone's clock less the (shortest) link delay.
    assert body[0][0] == "10996" and body[0][1:5] == ["0.25", "-0.5", "0.5", "0"]
    assert body[1][0] == "11996" and float(body[1][4]) == 90.0  # yaw in degrees
    assert body[-2][1:4] == ["0.25", "-0.5", "0"]  # landing: straight down from where it was
    assert body[-1][0] == "13896" and body[-1][1:5] == ["0", "0", "0", "0"]  # stopped: no setpoint

    back = read_cfclient(files[0].parent)
    assert len(back) == 400
    for k in range(400):
        ms = 10 * k  # since the first state sample, on the drone's clock
        streamed = [j for j in range(50) if 1996 + 20 * j <= ms]
        if ms < 996 or ms >= 3896:
            assert not back.setpoint.active[k] and not back.setpoint.pos[k].any(), k
            continue
        assert back.setpoint.active[k], k
        if 1996 <= ms < 2996:  # each streamed setpoint held until the next, its heading as sent
            assert back.setpoint.pos[k, 0] == 0.25 + 0.01 * streamed[-1], k
            assert back.setpoint.yaw[k] == np.pi / 2
        else:  # the take-off's goal, then the landing's
            assert back.setpoint.pos[k, 2] == (0.5 if ms < 1996 else 0.0) and back.setpoint.yaw[k] == 0.0


def test_no_host_setpoints_beside_a_logged_controller_setpoint(tmp_path: Path) -> None:
    log = read_flight(_flight(tmp_path / "f.mcap", ctrltarget=True))
    names = [f.name.split("-")[0] for f in export_csv(log, tmp_path / "csv")]
    assert names == ["state"]
