"""cfclient CSV log folders: block merging, units, and the round trip through a cfrl export."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfrl.errors import LogFileError
from cfrl.realdata import detect_format, load_flight
from cfrl.realdata.cfclient import read_cfclient


def _write(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")


@pytest.fixture
def folder(tmp_path):
    """A cfclient-style folder: state at 100 Hz, setpoints and motors at 50 Hz offset by 5 ms."""
    d = tmp_path / "20260302T03-26-43"
    d.mkdir()
    ts = np.arange(1000, 3000, 10)
    x = 0.001 * (ts - 1000) / 10  # 1 mm per sample
    _write(d / "state-20260302T03-26-43.csv",
           ["Timestamp", "stateEstimate.x", "stateEstimate.y", "stateEstimate.z",
            "stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw"],
           [(t, xi, 0.0, 0.5, 0.0, 10.0, 90.0) for t, xi in zip(ts, x, strict=True)])
    ts2 = np.arange(1005, 3000, 20)
    on = ts2 >= 1505
    _write(d / "sp-20260302T03-26-43.csv",
           ["Timestamp", "ctrltarget.x", "ctrltarget.y", "ctrltarget.z", "ctrltarget.yaw",
            "motor.m1", "motor.m2", "motor.m3", "motor.m4"],
           [(t, 0.3 * o, 0.0, 0.5 * o, 5.0 * o, *([40000 * int(o)] * 4))
            for t, o in zip(ts2, on, strict=True)])
    return d


def test_folder_merges_blocks_on_the_state_clock(folder):
    assert detect_format(folder) == "cfclient"
    f = load_flight(folder)
    assert f.fmt == "cfclient" and f.truth_source == "estimate" and len(f) == 200
    assert f.t[1] == pytest.approx(0.01) and f.onboard_ms[0] == 1000
    assert f.metadata["start_time_from"] == "folder name (local time)"
    # setpoints are held, not interpolated: first active at the first state sample after 1505 ms
    first, last = f.setpoint.window
    assert f.onboard_ms[first] == 1510 and last == len(f)
    assert set(np.unique(f.setpoint.pos[first:, 0])) == {0.3}
    # ctrltarget.yaw is the yaw-rate setpoint; the heading held is the one at rest (90°)
    assert f.setpoint.yaw_rate[first] == pytest.approx(math.radians(5.0))
    assert np.allclose(f.setpoint.yaw[first:], math.pi / 2) and np.all(f.setpoint.yaw[:first] == 0.0)
    # degrees in the file, radians inside; the legacy pitch sign turned right-handed
    x, y, z, w = f.truth.quat[0]
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert pitch == pytest.approx(-math.radians(10.0)) and yaw == pytest.approx(math.pi / 2)
    # velocity differentiated when the folder has none: 1 mm per 10 ms
    assert np.allclose(f.truth.vel[5:-5, 0], 0.1)


def test_broken_folders_are_refused(folder, tmp_path):
    (folder / "sp-20260302T03-26-43.csv").unlink()
    with pytest.raises(LogFileError, match="ctrltarget.x"):
        read_cfclient(folder)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LogFileError, match="no CSV files"):
        read_cfclient(empty)
    bad = tmp_path / "bad.csv"
    bad.write_text("Timestamp,stateEstimate.x\n1,2,3\n")
    with pytest.raises(LogFileError, match="columns"):
        read_cfclient(bad)
