"""``sim://?estimate_error=FILE``: the simulated controller sees a recorded estimate error."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.errors import ConfigError
from cfrl.firmware.commander import FwSetpoint, StabMode
from cfrl.firmware.estimate_track import EstimateTrack, load_track
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import parse_uri


def _track(tmp_path):
    t = np.array([0.0, 0.01, 0.02])
    pos = np.array([[0.0, 0.01, 0.0], [0.0, 0.02, 0.0], [0.0, 0.03, 0.0]])
    vel = np.array([[0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [0.3, 0.0, 0.0]])
    return EstimateTrack(t, pos, vel).save(tmp_path / "e.npz")


def test_the_error_starts_with_the_first_position_setpoint_and_is_held(tmp_path):
    path = _track(tmp_path)
    fw = Firmware(parse_uri(f"sim://?estimate_error={path}").with_changes(eeprom=tmp_path / "ee.json"),
                  lambda *_: None)
    pos, vel = [1.0, 2.0, 0.5], [0.0, 0.0, 0.0]
    idle = FwSetpoint()
    assert fw._with_recorded_error(100, idle, pos, vel) == (pos, vel)  # nothing before it
    sp = FwSetpoint()
    sp.mode_x = StabMode.ABS
    p, v = fw._with_recorded_error(200, sp, pos, vel)  # time zero: the first sample
    assert p == pytest.approx([1.0, 2.01, 0.5]) and v == pytest.approx([0.1, 0.0, 0.0])
    p, v = fw._with_recorded_error(215, idle, pos, vel)  # 15 ms on: the 10 ms sample, held
    assert p == pytest.approx([1.0, 2.02, 0.5]) and v == pytest.approx([0.2, 0.0, 0.0])
    p, _ = fw._with_recorded_error(900, idle, pos, vel)  # past the end: the last sample
    assert p == pytest.approx([1.0, 2.03, 0.5])


def test_a_bad_track_is_refused_with_one_line(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        parse_uri(f"sim://?estimate_error={tmp_path / 'none.npz'}")
    with pytest.raises(ConfigError, match="needs a file path"):
        parse_uri("sim://?estimate_error=")
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=np.array([0.0, 1.0]), pos=np.zeros((3, 3)), vel=np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="pos and vel"):
        load_track(bad)
    nan = tmp_path / "nan.npz"
    np.savez(nan, t=np.array([0.0]), pos=np.full((1, 3), np.nan), vel=np.zeros((1, 3)))
    with pytest.raises(ConfigError, match="non-finite"):
        load_track(nan)
