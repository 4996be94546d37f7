"""A recorded estimate error for the simulated Crazyflie to fly (``sim://?estimate_error=FILE``).

``cfrl sim replay --estimate-error`` through the link: the real flight's own onboard estimate
less its motion-capture truth (position m, velocity m/s), sampled at the flight's times from
its first active setpoint.  The simulated firmware adds it to the state its controller reads
from the moment the first position setpoint arrives, held from sample to sample, as the fast
path adds it at each setpoint row (:func:`cfrl.sim.replay.replay_setpoints`).  The estimate the
firmware logs stays its own; only the controller sees the recorded error.

File: an ``.npz`` with ``t`` (T,) s, ``pos`` (T, 3) m and ``vel`` (T, 3) m/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cfrl.errors import ConfigError


@dataclass(frozen=True)
class EstimateTrack:
    """The recorded error: ``t`` (T,) s from the first setpoint, ``pos`` (T, 3) m, ``vel`` (T, 3) m/s."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray

    def at(self, since_first_s: float) -> tuple[list[float], list[float]]:
        """The error in force ``since_first_s`` s after the first setpoint (the last sample at or
        before it; the first sample before that)."""
        i = int(np.searchsorted(self.t, since_first_s + 1e-9, side="right")) - 1
        i = min(max(i, 0), len(self.t) - 1)
        return self.pos[i].tolist(), self.vel[i].tolist()

    def save(self, path: Path) -> Path:
        np.savez(path, t=self.t, pos=self.pos, vel=self.vel)
        return path


def load_track(path: Path) -> EstimateTrack:
    """The track in ``path`` (ConfigError when it is missing or malformed)."""
    try:
        with np.load(path) as z:
            t, pos, vel = (np.asarray(z[k], dtype=float) for k in ("t", "pos", "vel"))
    except (OSError, KeyError, ValueError) as exc:
        raise ConfigError(f"sim:// option estimate_error={path}: not a readable track ({exc})") from None
    n = len(t)
    if n < 1 or pos.shape != (n, 3) or vel.shape != (n, 3) or np.any(np.diff(t) < 0):
        raise ConfigError(f"sim:// option estimate_error={path}: needs t (T,) rising, pos and vel (T, 3)")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(t))):
        raise ConfigError(f"sim:// option estimate_error={path}: non-finite values")
    return EstimateTrack(t, pos, vel)
