"""The sim-to-real gap: how far a simulated flight of a real flight's setpoints is from it.

(It lives with the services because it builds on :mod:`cfrl.analysis.metrics`, which the
simulation below must not import; the calibration's objective, the 3D path difference alone,
is computed in :mod:`cfrl.sim.calibrate`.)

Both flights are judged over the real flight's active window (from its first setpoint to its
last) on the same samples: each one's tracking error against the setpoints, per axis, and
the RMS difference between the two paths, per axis and in 3D.  Like is compared with like
(the same setpoints, the same controller), so the real drone's own lag behind position-only
setpoints, tens of centimetres, is in both tracking errors and cancels in the difference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.analysis.metrics import AXES, TrackingMetrics, tracking
from cfrl.errors import ConfigError


@dataclass(frozen=True)
class Gap:
    """``real`` and ``sim`` tracking against the setpoints (m), ``path_rms_m`` per axis and
    ``path_rms_3d_m`` the RMS of sim − real (m), over ``window_s`` (s since the flight's first
    sample) with ``samples`` samples."""

    real: TrackingMetrics
    sim: TrackingMetrics
    path_rms_m: dict[str, float]
    path_rms_3d_m: float
    window_s: tuple[float, float]
    samples: int

    def to_dict(self) -> dict[str, Any]:
        return {"real_rmse_m": self.real.rmse_m, "sim_rmse_m": self.sim.rmse_m,
                "real_rmse_3d_m": self.real.rmse_3d_m, "sim_rmse_3d_m": self.sim.rmse_3d_m,
                "path_rms_m": self.path_rms_m, "path_rms_3d_m": self.path_rms_3d_m,
                "window_s": list(self.window_s), "samples": self.samples}


def _check(t: np.ndarray, real: np.ndarray, sim: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> None:
    n = len(t)
    if real.shape != (n, 3) or ref.shape != (n, 3) or sim.shape[0] != n or sim.shape[-1] != 3:
        raise ConfigError("gap needs real, sim and setpoint positions sampled at the same times")
    if mask.shape != (n,) or mask.sum() < 2:
        raise ConfigError("gap needs at least two samples in the judged window")


def sim_to_real_gap(t: np.ndarray, real_pos: np.ndarray, sim_pos: np.ndarray, ref: np.ndarray,
                    mask: np.ndarray) -> Gap:
    """The gap between ``real_pos`` and ``sim_pos`` (T, 3) m against setpoints ``ref`` (T, 3)
    m, at times ``t`` (T,) s, over the samples where ``mask`` (T,) is true."""
    t, real_pos, sim_pos, ref = (np.asarray(a, dtype=float) for a in (t, real_pos, sim_pos, ref))
    mask = np.asarray(mask, dtype=bool)
    _check(t, real_pos, sim_pos, ref, mask)
    d = sim_pos[mask] - real_pos[mask]
    per_axis = np.sqrt(np.mean(d**2, axis=0))
    return Gap(real=tracking(real_pos[mask], ref[mask]), sim=tracking(sim_pos[mask], ref[mask]),
               path_rms_m={a: float(v) for a, v in zip(AXES, per_axis, strict=True)},
               path_rms_3d_m=float(np.sqrt(np.mean(np.sum(d**2, axis=1)))),
               window_s=(float(t[mask][0]), float(t[mask][-1])), samples=int(mask.sum()))
