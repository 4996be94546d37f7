"""A real flight as numpy arrays in SI units, whatever file it came from.

The parsers (:mod:`cfrl.realdata.nanobench`, :mod:`cfrl.realdata.cfclient`) convert the
files' degrees and deg/s at the boundary, so everything here is metres, m/s, radians,
rad/s, volts and seconds.  ``raw`` keeps the firmware's own log
variables (``group.var``) in firmware units, for recording them as raw log blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.errors import LogFileError

REST_SPEED_M_S = 0.05
"""Below this speed, with the motors off, the drone is taken to rest on the floor (m/s)."""


def yaw_of(quat: np.ndarray) -> np.ndarray:
    """Yaw, rad, of quaternions (…, 4) x, y, z, w (ZYX Euler)."""
    x, y, z, w = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def held_heading(quat: np.ndarray, active: np.ndarray) -> np.ndarray:
    """The yaw setpoint (rad) where a file logs none: the heading the drone had at rest
    before its first setpoint, held while setpoints are active (0 elsewhere).

    The firmware logs only the yaw *rate* setpoint (``ctrltarget.yaw``); a take-off with the
    high-level commander keeps the current heading, and these flights never turn."""
    idx = np.flatnonzero(active)
    k = max(int(idx[0]) - 1, 0) if len(idx) else 0
    return np.where(active, float(yaw_of(quat[k])), 0.0)


@dataclass(frozen=True)
class SetpointStream:
    """The position setpoints the drone's controller received, sampled with the flight.

    ``t`` (T,) s since the flight's first sample; ``pos`` (T, 3) m world frame; ``yaw`` (T,)
    rad, the heading to hold; ``active`` (T,) bool, False where the drone had no setpoint
    (motors stopped: on the ground before take-off and after landing).  Each sample holds
    until the next one.  ``yaw_rate`` (T,) rad/s is the yaw-rate setpoint where the file has
    one: the firmware's ``ctrltarget.yaw`` logs ``setpoint.attitudeRate.yaw``, not an angle.
    """

    t: np.ndarray
    pos: np.ndarray
    yaw: np.ndarray
    active: np.ndarray
    yaw_rate: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        if self.pos.shape != (n, 3) or self.yaw.shape != (n,) or self.active.shape != (n,) \
                or (self.yaw_rate is not None and self.yaw_rate.shape != (n,)):
            raise LogFileError("setpoint arrays disagree in length")

    @property
    def window(self) -> tuple[int, int]:
        """First and one-past-last index of the active setpoints (the flight proper)."""
        idx = np.flatnonzero(self.active)
        if len(idx) == 0:
            raise LogFileError("the flight has no active setpoint: the drone never flew")
        return int(idx[0]), int(idx[-1]) + 1

    def slice(self, start: int, stop: int) -> SetpointStream:
        """Samples ``start:stop``, times unchanged."""
        return SetpointStream(self.t[start:stop], self.pos[start:stop], self.yaw[start:stop],
                              self.active[start:stop],
                              None if self.yaw_rate is None else self.yaw_rate[start:stop])


@dataclass(frozen=True)
class Attitude:
    """A pose series: ``pos`` (T, 3) m, ``vel`` (T, 3) m/s (world), ``quat`` (T, 4) x, y, z, w
    body to world."""

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray


@dataclass
class RealFlight:
    """One real flight.

    ``t`` (T,) s since the first sample, ``start_unix`` the host time of that sample (s since
    the UNIX epoch, None when the file has no host clock).  ``truth`` is the best position the
    file has (motion capture when there is one, else the onboard estimate) and
    ``truth_source`` says which; ``estimate`` is the onboard state estimate when the file has
    one besides.  ``gyro`` (T, 3) rad/s body frame, ``motors`` (T, 4) PWM counts 0–65535,
    ``vbat`` (T,) V, each None when absent (``onboard_ms`` likewise).  ``raw`` maps firmware
    log names (``group.var``) to (T,) arrays in firmware units (degrees, deg/s, g, PWM) as the
    firmware would log them.
    """

    name: str
    fmt: str
    source: str
    sha256: str
    t: np.ndarray
    start_unix: float | None
    truth: Attitude
    truth_source: str
    setpoint: SetpointStream
    estimate: Attitude | None = None
    gyro: np.ndarray | None = None
    motors: np.ndarray | None = None
    vbat: np.ndarray | None = None
    raw: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    onboard_ms: np.ndarray | None = None
    """The drone's clock at each sample, ms (cfclient's ``Timestamp``), None when unknown."""

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration_s(self) -> float:
        """Span of the samples, s."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def rest_position(self) -> np.ndarray:
        """Where the drone stood before take-off, m: the mean truth position over the samples
        before the first active setpoint (the first sample when the flight starts in the air)."""
        first, _ = self.setpoint.window
        before = slice(0, max(first, 1))
        return self.truth.pos[before].mean(axis=0)

    def initial_yaw(self) -> float:
        """Yaw at the first sample, rad (from the truth quaternion)."""
        return float(yaw_of(self.truth.quat[0]))

    def starts_on_ground(self) -> bool:
        """True when the drone was at rest with its motors off before the first setpoint."""
        first, _ = self.setpoint.window
        if first == 0:
            return False
        speed = np.linalg.norm(self.truth.vel[:first], axis=1)
        return bool(np.all(speed < REST_SPEED_M_S))


def _cut(a: np.ndarray | None, n: int) -> np.ndarray | None:
    return None if a is None else a[:n]


def head(flight: RealFlight, seconds: float) -> RealFlight:
    """The first ``seconds`` s of ``flight`` (every series cut at the same sample), for quick
    checks on part of a flight; its name says it is a slice."""
    if not seconds > 0:
        raise LogFileError("a slice of a flight needs a positive length in seconds")
    n = int(np.searchsorted(flight.t, flight.t[0] + seconds, side="right"))
    if n < 2:
        raise LogFileError(f"{flight.name}: fewer than two samples in its first {seconds:g} s")
    est = flight.estimate
    return RealFlight(
        name=f"{flight.name}[0:{seconds:g}s]", fmt=flight.fmt, source=flight.source, sha256=flight.sha256,
        t=flight.t[:n], start_unix=flight.start_unix,
        truth=Attitude(flight.truth.pos[:n], flight.truth.vel[:n], flight.truth.quat[:n]),
        truth_source=flight.truth_source, setpoint=flight.setpoint.slice(0, n),
        estimate=None if est is None else Attitude(est.pos[:n], est.vel[:n], est.quat[:n]),
        gyro=_cut(flight.gyro, n), motors=_cut(flight.motors, n), vbat=_cut(flight.vbat, n),
        raw={k: v[:n] for k, v in flight.raw.items()}, metadata=dict(flight.metadata),
        onboard_ms=_cut(flight.onboard_ms, n))
