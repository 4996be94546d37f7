"""Tracking and step-response metrics (SI units: m, s)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class TrackingMetrics:
    """Per-axis RMSE and max absolute error of a path against its reference, m."""

    rmse_m: dict[str, float]
    max_error_m: dict[str, float]
    rmse_3d_m: float

    def to_dict(self) -> dict:
        return asdict(self)


def tracking(pos: np.ndarray, ref: np.ndarray) -> TrackingMetrics:
    """Metrics of positions ``pos`` (T, 3) against reference ``ref`` (T, 3), both m."""
    pos = np.asarray(pos, dtype=float)
    ref = np.asarray(ref, dtype=float)
    if pos.shape != ref.shape or pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0:
        raise ValueError("pos and ref must both be (T, 3) with T > 0")
    err = pos - ref
    rmse = np.sqrt(np.mean(err**2, axis=0))
    mx = np.max(np.abs(err), axis=0)
    return TrackingMetrics(
        rmse_m={a: float(v) for a, v in zip(AXES, rmse, strict=True)},
        max_error_m={a: float(v) for a, v in zip(AXES, mx, strict=True)},
        rmse_3d_m=float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
    )


@dataclass(frozen=True)
class StepMetrics:
    """Step-response characteristics of a response normalised to a unit step.

    rise_time_s (10–90 %), settling_time_s (2 %), overshoot (fraction, 0.19 = 19 %), peak
    (normalised peak value), as python-control's ``step_info`` defines them.
    """

    rise_time_s: float
    settling_time_s: float
    overshoot: float
    peak: float

    def to_dict(self) -> dict:
        return asdict(self)


def load_step_analysis() -> None:
    """Import python-control now (2–3 s on a slow host), before a step flight takes off:
    imported while the drone hovers it holds the interpreter, which an in-process simulated
    drone shares, and keeps the drone in the air that much longer."""
    import control  # noqa: F401


def step_response(t: np.ndarray, y: np.ndarray, y0: float, y1: float) -> StepMetrics:
    """Metrics of response ``y`` (m) at times ``t`` (s, from the step) for a step y0 → y1."""
    import control

    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y1 == y0:
        raise ValueError("a step needs y1 != y0")
    yn = (y - y0) / (y1 - y0)
    try:
        info = control.step_info(yn, T=t - t[0], yfinal=1.0)
    except (IndexError, ValueError):
        # python-control cannot index a response that never reaches 90 % of the step: it has
        # no rise or settling time, but its peak and overshoot are still defined
        peak = float(np.max(np.abs(yn)))
        return StepMetrics(rise_time_s=float("nan"), settling_time_s=float("nan"),
                           overshoot=max(0.0, peak - 1.0), peak=peak)
    return StepMetrics(
        rise_time_s=float(info["RiseTime"]),
        settling_time_s=float(info["SettlingTime"]),
        overshoot=float(info["Overshoot"]) / 100.0,
        peak=float(info["Peak"]),
    )
