"""A writer killed with SIGKILL leaves a log that reads back to within its last second."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cfrl.telemetry import read_flight

# The child records like a flight: 100 Hz state plus a raw log block, host time from the clock.
# With QUIET set it records 20 samples and then blocks, like a flight waiting on a slow call.
_WRITER = """
import sys, time
from cfrl.telemetry import FlightRecorder
path, quiet = sys.argv[1], sys.argv[2] == "quiet"
rec = FlightRecorder(path, {"command": "crash test", "uri": "sim://"}, {"gains.json": b'{"kp_xy": 0.4}'})
rec.event("trajectory_start")
print("ready", flush=True)
k = 0
while True:
    t = time.time()
    rec.state((0.001 * k, 0.0, 1.0), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0), host_t=t, onboard_ms=10 * k)
    rec.log_block("motor", {"motor.m1": 37000 + k}, host_t=t, onboard_ms=10 * k)
    k += 1
    if quiet and k == 20:
        time.sleep(3600)
    time.sleep(0.01)
"""


def _run_and_kill(path: Path, mode: str, run_s: float) -> float:
    child = subprocess.Popen([sys.executable, "-c", _WRITER, str(path), mode],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        time.sleep(run_s)
        killed_at = time.time()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    return killed_at


@pytest.mark.timeout(60)
def test_sigkill_mid_flight_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    killed_at = _run_and_kill(path, "busy", 2.5)
    log = read_flight(path)
    assert not log.complete and "recovered" in log.warnings[0]
    assert log.info["command"] == "crash test" and log.info["uri"] == "sim://"
    assert log.attachments["gains.json"] == b'{"kp_xy": 0.4}'
    assert log.first_event("trajectory_start") is not None
    lost_s = killed_at - log.state.t[-1]
    assert 0 <= lost_s < 1.0, f"lost the last {lost_s:.2f} s"
    # Everything before the loss is there, in order and without gaps.
    np.testing.assert_array_equal(log.state.onboard_ms, 10 * np.arange(len(log.state)))
    assert len(log.log_blocks["motor"]) >= len(log.state) - 1


@pytest.mark.timeout(60)
def test_sigkill_while_the_writer_is_idle_loses_nothing(tmp_path: Path) -> None:
    # No write comes along to trigger a flush: the background flusher must have written them.
    path = tmp_path / "idle.mcap"
    _run_and_kill(path, "quiet", 1.5)
    log = read_flight(path)
    assert len(log.state) == 20 and len(log.log_blocks["motor"]) == 20
