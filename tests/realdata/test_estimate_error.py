"""A real flight's own estimate error: position, velocity and attitude less the mount offset."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cfrl.geometry import quat_conj, quat_from_rpy, quat_mul, rpy_from_quat
from cfrl.realdata import load_flight, shared_flight
from cfrl.realdata.estimate_error import logged_estimate_error, mount_offset
from cfrl.realdata.flight import Attitude, head


@pytest.fixture(scope="module")
def helix():
    """The slow helix's first 8 s: still on the floor, take-off, the first climb."""
    return head(load_flight(shared_flight("helix")), 8.0)


def _tilt_deg(q: np.ndarray) -> np.ndarray:
    """Rotation angle of each quaternion, degrees."""
    return np.degrees(2.0 * np.arcsin(np.clip(np.linalg.norm(q[..., :3], axis=-1), 0.0, 1.0)))


def _with_estimate_quat(flight, quat):
    est = flight.estimate
    return dataclasses.replace(flight, estimate=Attitude(est.pos, est.vel, quat))


def test_the_mount_offset_is_what_the_still_drone_shows(helix):
    # standing still, the controller did nothing: the estimate and the motion-capture attitude
    # differ only by how the markers sit on the frame, so after removing the offset the error
    # there is a fraction of the offset (the EKF's own noise at rest)
    e = logged_estimate_error(helix)
    first = int(np.flatnonzero(helix.setpoint.active)[0])
    raw = quat_mul(helix.estimate.quat[:first], quat_conj(helix.truth.quat[:first]))
    assert np.median(_tilt_deg(raw)) > 1.0  # this flight's markers sit 2.5° off its IMU in pitch
    assert np.median(_tilt_deg(e.att[:first])) < 0.2
    assert np.allclose(np.linalg.norm(e.att, axis=1), 1.0)
    assert e.mount_deg() is not None and abs(e.mount_deg()[1]) > 2.0


def test_a_mount_rotation_changes_the_offset_not_the_error(helix):
    # the same flight with its IMU turned 3° further in pitch on the frame (body frame, fixed):
    # what the controller is said to have seen does not change; the offset takes it all
    turn = quat_from_rpy(np.radians([0.0, 3.0, 0.0]))
    turned = _with_estimate_quat(helix, quat_mul(helix.estimate.quat, turn))
    a, b = logged_estimate_error(helix), logged_estimate_error(turned)
    assert np.max(_tilt_deg(quat_mul(a.att, quat_conj(b.att)))) < 1e-6
    assert b.mount_deg()[1] - a.mount_deg()[1] == pytest.approx(3.0, abs=0.05)


def test_an_error_that_starts_in_the_air_is_kept(helix):
    # a 2° roll of the estimate (world frame) from the first setpoint on: not a mount offset,
    # so the error shows it whole
    first = int(np.flatnonzero(helix.setpoint.active)[0])
    roll = quat_from_rpy(np.radians([2.0, 0.0, 0.0]))
    q = helix.estimate.quat.copy()
    q[first:] = quat_mul(roll, q[first:])
    a, b = logged_estimate_error(helix), logged_estimate_error(_with_estimate_quat(helix, q))
    diff = np.degrees(rpy_from_quat(quat_mul(b.att[first:], quat_conj(a.att[first:]))))
    assert np.allclose(diff[:, 0], 2.0, atol=1e-6) and np.allclose(diff[:, 1:], 0.0, atol=1e-6)
    assert np.max(_tilt_deg(quat_mul(a.att[:first], quat_conj(b.att[:first])))) < 1e-6


def test_a_flight_without_still_rows_has_no_offset_to_remove(helix):
    first = int(np.flatnonzero(helix.setpoint.active)[0])
    moving = dataclasses.replace(helix, truth=Attitude(helix.truth.pos, helix.truth.vel + 1.0,
                                                       helix.truth.quat))
    assert mount_offset(moving) is None
    e = logged_estimate_error(moving)
    assert e.mount is None and e.mount_deg() is None
    raw = quat_mul(helix.estimate.quat, quat_conj(helix.truth.quat))
    assert np.max(_tilt_deg(quat_mul(e.att, quat_conj(raw)))) < 1e-4  # nothing removed
    assert first > 0
