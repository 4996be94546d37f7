"""``sim://?estimate_error=FILE``: the simulated controller sees a recorded estimate error."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.errors import ConfigError
from cfrl.firmware.commander import FwSetpoint, StabMode
from cfrl.firmware.estimate_track import EstimateTrack, load_track
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import parse_uri
from cfrl.geometry import quat_from_rpy, rpy_from_quat


def _track(tmp_path):
    t = np.array([0.0, 0.01, 0.02])
    pos = np.array([[0.0, 0.01, 0.0], [0.0, 0.02, 0.0], [0.0, 0.03, 0.0]])
    vel = np.array([[0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [0.3, 0.0, 0.0]])
    return EstimateTrack(t, pos, vel, _ATT).save(tmp_path / "e.npz")


# the attitude error of each sample: a yaw of 0°, 10° and 20° about the world z
_ATT = np.array([[0.0, 0.0, np.sin(np.radians(a) / 2), np.cos(np.radians(a) / 2)] for a in (0, 10, 20)])


def test_the_error_starts_with_the_first_position_setpoint_and_is_held(tmp_path):
    path = _track(tmp_path)
    fw = Firmware(parse_uri(f"sim://?estimate_error={path}").with_changes(eeprom=tmp_path / "ee.json"),
                  lambda *_: None)
    pos, vel = [1.0, 2.0, 0.5], [0.0, 0.0, 0.0]
    # the drone's own estimate: rolled 30° (about x), so a yaw error applied in the world frame
    # (att ⊗ q) turns its body x; the controller sees yaw 10° with the roll kept
    quat = [np.sin(np.radians(15.0)), 0.0, 0.0, np.cos(np.radians(15.0))]
    idle = FwSetpoint()
    assert fw._with_recorded_error(100, idle, pos, vel, quat) == (pos, vel, quat)  # nothing before it
    sp = FwSetpoint()
    sp.mode_x = StabMode.ABS
    p, v, q = fw._with_recorded_error(200, sp, pos, vel, quat)  # time zero: the first sample
    assert p == pytest.approx([1.0, 2.01, 0.5]) and v == pytest.approx([0.1, 0.0, 0.0])
    assert q == pytest.approx(quat)
    p, v, q = fw._with_recorded_error(215, idle, pos, vel, quat)  # 15 ms on: the 10 ms sample, held
    assert p == pytest.approx([1.0, 2.02, 0.5]) and v == pytest.approx([0.2, 0.0, 0.0])
    want = quat_from_rpy(np.radians([30.0, 0.0, 10.0]))  # ZYX: yaw applied after the roll
    assert np.allclose(q, want) or np.allclose(q, -want)
    p, _, q = fw._with_recorded_error(900, idle, pos, vel, quat)  # past the end: the last sample
    assert p == pytest.approx([1.0, 2.03, 0.5])
    assert np.degrees(rpy_from_quat(np.array(q)))[2] == pytest.approx(20.0)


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
    ok = {"t": np.array([0.0]), "pos": np.zeros((1, 3)), "vel": np.zeros((1, 3))}
    np.savez(bad, **ok, att=np.zeros((2, 4)))
    with pytest.raises(ConfigError, match="att must be"):
        load_track(bad)
    np.savez(bad, **ok, att=np.array([[0.0, 0.0, 0.0, 2.0]]))
    with pytest.raises(ConfigError, match="non-unit"):
        load_track(bad)
    np.savez(bad, **ok)  # a track of position and velocity only leaves the attitude alone
    assert load_track(bad).att is None
