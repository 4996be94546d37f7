"""A real flight's own state-estimate error: what its controller saw, less the truth.

The real controller held its onboard *estimate* on the setpoints, and that estimate is off the
motion-capture truth.  A replay that wants the real path flies that error too (``cfrl sim replay
--estimate-error``): position and velocity are the estimate less the truth; the attitude is the
rotation that takes the truth's attitude into the estimate's (``q_est = att ⊗ q_truth``, world
frame).

Before the attitudes are compared, the estimate is taken back by the **mount offset**: the
rotation between the estimate and the truth while the drone stood still on the floor before
take-off (body frame, ``q_est = q_truth ⊗ mount``).  A motion-capture body frame is defined
from the markers, not from the IMU, so the two frames differ by a fixed rotation that has
nothing to do with what the controller did: on the five shared flights it is 0.7–2.5° in pitch
and up to 1° in roll, and the in-air difference keeps most of it.  Flown without that removal,
the offset is a lean the simulated drone fights all flight, which the real one never had
(``bench/results/estimate_injection.json`` flies both ways).  A flight with no
still rows before its first setpoint has no measurable offset (``mount`` None, nothing removed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrl.errors import ConfigError
from cfrl.geometry import quat_conj, quat_mul
from cfrl.realdata.flight import RealFlight

STILL_SPEED_MPS = 0.05
"""Truth speed below which a row before the first setpoint counts as standing still, m/s."""
MIN_STILL_ROWS = 10
"""Still rows needed to measure the mount offset (0.1 s at NanoBench's 100 Hz)."""


@dataclass(frozen=True)
class LoggedError:
    """``pos`` (T, 3) m, ``vel`` (T, 3) m/s and ``att`` (T, 4) x, y, z, w unit quaternions at the
    flight's times; ``mount`` (4,) the body-frame offset taken out of the estimate's attitude,
    or None where the flight gave no still rows to measure it."""

    pos: np.ndarray
    vel: np.ndarray
    att: np.ndarray
    mount: np.ndarray | None

    def mount_deg(self) -> list[float] | None:
        """:func:`mount_deg` of this error's mount offset."""
        return mount_deg(self.mount)


def mount_deg(mount: np.ndarray | None) -> list[float] | None:
    """A mount offset (:func:`mount_offset`) as a small-angle rotation vector, degrees (x, y, z
    body axes; its w > 0), or None for none."""
    if mount is None:
        return None
    return [float(v) for v in np.degrees(2.0 * mount[:3])]


def has_estimate_error(flight: RealFlight) -> bool:
    """Whether the flight logged an onboard estimate beside a motion-capture truth (what
    :func:`logged_estimate_error` needs)."""
    return flight.estimate is not None and flight.truth_source != "estimate"


def _unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _hemisphere(q: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``q`` with each row's sign flipped where it points away from ``like`` (same rotation)."""
    return np.where((np.sum(q * like, axis=-1) < 0.0)[..., None], -q, q)


def mount_offset(flight: RealFlight) -> np.ndarray | None:
    """The body-frame rotation from the truth's attitude to the estimate's while the drone
    stood still before its first active setpoint (x, y, z, w), or None without enough such rows."""
    est = flight.estimate
    if est is None:
        return None
    active = np.flatnonzero(flight.setpoint.active)
    first = int(active[0]) if len(active) else len(flight.t)
    still = np.zeros(len(flight.t), dtype=bool)
    still[:first] = np.linalg.norm(np.nan_to_num(flight.truth.vel[:first]), axis=1) < STILL_SPEED_MPS
    still &= np.all(np.isfinite(flight.truth.quat), axis=1) & np.all(np.isfinite(est.quat), axis=1)
    if still.sum() < MIN_STILL_ROWS:
        return None
    qt, qe = _unit(flight.truth.quat[still]), _unit(est.quat[still])
    rel = quat_mul(quat_conj(qt), qe)
    rel = _hemisphere(rel, np.array([0.0, 0.0, 0.0, 1.0]))
    return _unit(rel.mean(axis=0))


def logged_estimate_error(flight: RealFlight) -> LoggedError:
    """The flight's onboard estimate less its truth (0 / identity where either is missing); a
    ConfigError where the flight has no motion-capture truth beside an estimate."""
    est = flight.estimate
    if not has_estimate_error(flight) or est is None:  # est: narrowed for the type checker
        raise ConfigError(f"{flight.name}: the estimate error needs both the onboard estimate and a "
                          "motion-capture truth, and this flight has not both")
    mount = mount_offset(flight)
    qe = _unit(est.quat)
    if mount is not None:
        qe = quat_mul(qe, quat_conj(mount))
    qt = _unit(flight.truth.quat)
    att = _hemisphere(quat_mul(qe, quat_conj(qt)), np.array([0.0, 0.0, 0.0, 1.0]))
    bad = ~np.all(np.isfinite(att), axis=1)
    att[bad] = (0.0, 0.0, 0.0, 1.0)
    return LoggedError(pos=np.nan_to_num(est.pos - flight.truth.pos),
                       vel=np.nan_to_num(est.vel - flight.truth.vel), att=_unit(att), mount=mount)
