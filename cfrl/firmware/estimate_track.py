"""A recorded estimate error for the simulated Crazyflie to fly (``sim://?estimate_error=FILE``).

``cfrl sim replay --estimate-error`` through the link: the real flight's own onboard estimate
less its motion-capture truth (position m, velocity m/s, and the attitude as a rotation,
:mod:`cfrl.realdata.estimate_error`), sampled at the flight's times from its first active
setpoint.  The simulated firmware applies it to the state its controller reads from the moment
the first position setpoint arrives, held from sample to sample, as the fast path does at each
setpoint row (:func:`cfrl.sim.replay.replay_setpoints`).  The estimate the firmware logs stays
its own; only the controller sees the recorded error.  The gyro is not touched.

File: an ``.npz`` with ``t`` (T,) s, ``pos`` (T, 3) m, ``vel`` (T, 3) m/s and, optionally,
``att`` (T, 4) x, y, z, w unit quaternions (``q_seen = att ⊗ q_estimate``, world frame; a
track without it leaves the attitude alone).
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cfrl.errors import ConfigError

UNIT_TOL = 1e-6
"""How far from unit length an attitude sample may be (a track is written normalised)."""


@dataclass(frozen=True)
class EstimateTrack:
    """The recorded error: ``t`` (T,) s from the first setpoint, ``pos`` (T, 3) m, ``vel`` (T, 3)
    m/s, ``att`` (T, 4) quaternions or None."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    att: np.ndarray | None = None

    def index(self, since_first_s: float) -> int:
        """The sample in force ``since_first_s`` s after the first setpoint (the last at or
        before it; the first before that)."""
        i = int(np.searchsorted(self.t, since_first_s + 1e-9, side="right")) - 1
        return min(max(i, 0), len(self.t) - 1)

    def save(self, path: Path) -> Path:
        extra = {} if self.att is None else {"att": self.att}
        np.savez(path, t=self.t, pos=self.pos, vel=self.vel, **extra)
        return path


def load_track(path: Path) -> EstimateTrack:
    """The track in ``path`` (ConfigError when it is missing or malformed)."""
    try:
        with np.load(path) as z:
            t, pos, vel = (np.asarray(z[k], dtype=float) for k in ("t", "pos", "vel"))
            att = np.asarray(z["att"], dtype=float) if "att" in z.files else None
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        # numpy's refusal of a non-array file is a paragraph about pickles: not for the user
        reason = ("not a .npz file of arrays" if "pickle" in str(exc) or isinstance(
            exc, EOFError | zipfile.BadZipFile) else str(exc).splitlines()[0] if str(exc) else
            type(exc).__name__)
        raise ConfigError(f"sim:// option estimate_error={path}: not a readable track ({reason})") from None
    n = len(t)
    if n < 1 or pos.shape != (n, 3) or vel.shape != (n, 3) or np.any(np.diff(t) < 0):
        raise ConfigError(f"sim:// option estimate_error={path}: needs t (T,) rising, pos and vel (T, 3)")
    if att is not None and att.shape != (n, 4):
        raise ConfigError(f"sim:// option estimate_error={path}: att must be (T, 4) quaternions")
    if not all(np.all(np.isfinite(a)) for a in (t, pos, vel) + (() if att is None else (att,))):
        raise ConfigError(f"sim:// option estimate_error={path}: non-finite values")
    if att is not None and np.any(np.abs(np.linalg.norm(att, axis=1) - 1.0) > UNIT_TOL):
        raise ConfigError(f"sim:// option estimate_error={path}: att holds non-unit quaternions")
    return EstimateTrack(t, pos, vel, att)
