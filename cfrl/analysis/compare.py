"""Compare flights against the references recorded with them (``cfrl compare-logs``).

Input is plain arrays (:class:`FlightSeries`, built from a flight log by the services layer),
so this module knows nothing of MCAP.  Each flight is aligned on its ``trajectory_start``
event, judged from there to its ``trajectory_end`` event against its own recorded reference
(interpolated at the state's host times), and gets per-axis RMSE and max error; step tests
also get python-control's step metrics, hovers the hold error.  Times s, positions m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cfrl.analysis.metrics import AXES, StepMetrics, TrackingMetrics, step_response, tracking
from cfrl.errors import ConfigError, LogFileError

REFERENCE_KINDS = ("helix", "step", "hover")
# Trajectory names a log may carry, mapped to how it is judged.
_KIND_OF = {"helix": "helix", "circle": "helix", "step": "step", "hover": "hover"}
HOVER_SPAN_M = 1e-3  # a reference that moves less than this on every axis is a hold
MIN_STEP_SAMPLES = 10


@dataclass
class FlightSeries:
    """One flight to compare: state host times ``t`` (N,) s and positions ``pos`` (N, 3) m,
    reference host times ``ref_t`` (M,) s and positions ``ref_pos`` (M, 3) m, flight-phase
    ``events`` as (host time s, phase), and the trajectory name the log declares, if any."""

    label: str
    t: np.ndarray
    pos: np.ndarray
    ref_t: np.ndarray
    ref_pos: np.ndarray
    events: list[tuple[float, str]] = field(default_factory=list)
    kind_hint: str | None = None


@dataclass(frozen=True)
class HoldMetrics:
    """Distance from the held point over the judged window: mean and max, m."""

    mean_m: float
    max_m: float


@dataclass
class FlightResult:
    """One flight, judged.  ``t`` (K,) s since trajectory_start; ``pos`` and ``ref`` (K, 3) m
    are the judged samples and the reference at the same times (for plots)."""

    label: str
    kind: str
    window: tuple[float, float]
    t: np.ndarray
    pos: np.ndarray
    ref: np.ndarray
    tracking: TrackingMetrics
    step: StepMetrics | None = None
    step_axis: str | None = None
    step_size_m: float | None = None
    hold: HoldMetrics | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        """Length of the judged window, s."""
        return float(self.t[-1] - self.t[0])


@dataclass(frozen=True)
class Row:
    """One line of the side-by-side table: a metric's value per flight (None where it does
    not apply) and the index of the best one (None if no comparison makes sense)."""

    key: str
    name: str
    values: tuple[float | None, ...]
    best: int | None


@dataclass
class Comparison:
    """The judged flights in input order and ``ranking``: their indices, best 3D RMSE first."""

    results: list[FlightResult]
    ranking: list[int]

    def rows(self) -> list[Row]:
        """The table rows: RMSE and max error per axis, 3D RMSE, step and hold metrics."""
        rs = self.results
        spec: list[tuple[str, str, list[float | None], str]] = []
        for a in AXES:
            spec.append((f"rmse_{a}", f"RMSE {a} [m]", [r.tracking.rmse_m[a] for r in rs], "min"))
        spec.append(("rmse_3d", "RMSE 3D [m]", [r.tracking.rmse_3d_m for r in rs], "min"))
        for a in AXES:
            spec.append((f"max_{a}", f"max error {a} [m]", [r.tracking.max_error_m[a] for r in rs], "min"))
        if any(r.step for r in rs):
            def sv(name: str) -> list[float | None]:
                return [getattr(r.step, name) if r.step else None for r in rs]

            spec += [("rise_time", "rise time [s]", sv("rise_time_s"), "min"),
                     ("settling_time", "settling time [s]", sv("settling_time_s"), "min"),
                     ("overshoot", "overshoot [%]",
                      [None if v is None else 100 * v for v in sv("overshoot")], "min"),
                     ("peak", "peak [-]", sv("peak"), "near1")]
        if any(r.hold for r in rs):
            spec += [("hold_mean", "hold error mean [m]", [r.hold.mean_m if r.hold else None for r in rs],
                      "min"),
                     ("hold_max", "hold error max [m]", [r.hold.max_m if r.hold else None for r in rs],
                      "min")]
        spec.append(("duration", "judged window [s]", [r.duration_s for r in rs], "none"))
        return [Row(k, n, tuple(v), _best(v, how)) for k, n, v, how in spec]


def _best(values: list[float | None], how: str) -> int | None:
    score = [(abs(v - 1.0) if how == "near1" else v) for v in values
             if v is not None and np.isfinite(v)]
    if how == "none" or len(score) < 2:
        return None
    target = min(score)
    for i, v in enumerate(values):
        if v is not None and np.isfinite(v) and (abs(v - 1.0) if how == "near1" else v) == target:
            return i
    return None


def infer_kind(ref_pos: np.ndarray) -> str:
    """Guess how a reference is judged: ``hover`` if it holds still, ``step`` if one jump makes
    most of its path, else ``helix`` (path tracking)."""
    ref_pos = np.asarray(ref_pos, dtype=float)
    if len(ref_pos) < 2 or np.ptp(ref_pos, axis=0).max() < HOVER_SPAN_M:
        return "hover"
    hops = np.linalg.norm(np.diff(ref_pos, axis=0), axis=1)
    return "step" if hops.max() > 0.9 * hops.sum() else "helix"


def _window(f: FlightSeries, warnings: list[str]) -> tuple[float, float]:
    starts = [t for t, ph in f.events if ph == "trajectory_start"]
    if starts:
        t0 = min(starts)
    else:
        t0 = float(f.ref_t[0])
        warnings.append(f"{f.label}: no trajectory_start event; aligned on the first reference sample")
    ends = [t for t, ph in f.events if ph == "trajectory_end" and t >= t0]
    if ends:
        return t0, min(ends)
    t1 = float(min(f.t[-1], f.ref_t[-1]))
    warnings.append(f"{f.label}: no trajectory_end event; judged to the last sample, "
                    f"{t1 - t0:.1f} s after trajectory_start")
    return t0, t1


def _step(f: FlightSeries, t: np.ndarray, pos: np.ndarray, ref: np.ndarray,
          res: FlightResult) -> None:
    a = int(np.argmax(np.ptp(ref, axis=0)))
    y0, y1 = float(ref[0, a]), float(ref[-1, a])
    if abs(y1 - y0) < HOVER_SPAN_M:
        raise ConfigError(f"{f.label}: its reference has no step to measure; try --reference helix")
    after = np.abs(ref[:, a] - y0) > abs(y1 - y0) / 2
    k = int(np.argmax(after))
    res.step_axis, res.step_size_m = AXES[a], y1 - y0
    if after.sum() < MIN_STEP_SAMPLES:
        res.warnings.append(f"{f.label}: only {int(after.sum())} samples after the step; no step metrics")
        return
    res.step = step_response(t[k:] - t[k], pos[k:, a], y0, y1)


def judge(f: FlightSeries, kind: str = "auto") -> FlightResult:
    """Judge one flight against its recorded reference as ``kind`` (helix, step, hover, auto)."""
    if kind != "auto" and kind not in REFERENCE_KINDS:
        raise ConfigError(f"reference must be one of {', '.join(REFERENCE_KINDS)} or auto, got {kind!r}")
    if len(f.ref_t) < 2:
        raise LogFileError(f"{f.label} has no reference trajectory recorded; nothing to judge it against")
    warnings: list[str] = []
    t0, t1 = _window(f, warnings)
    lo, hi = max(t0, float(f.ref_t[0])), min(t1, float(f.ref_t[-1]))
    keep = (f.t >= lo) & (f.t <= hi)
    if keep.sum() < 2:
        raise LogFileError(f"{f.label}: fewer than two state samples between trajectory start and end")
    t, pos = f.t[keep], f.pos[keep]
    ref = np.stack([np.interp(t, f.ref_t, f.ref_pos[:, i]) for i in range(3)], axis=1)
    if kind == "auto":
        kind = _KIND_OF.get((f.kind_hint or "").lower()) or infer_kind(ref)
    ok = np.all(np.isfinite(pos), axis=1)
    if not ok.all():
        warnings.append(f"{f.label}: ignored {int((~ok).sum())} state samples with NaN positions")
        t, pos, ref = t[ok], pos[ok], ref[ok]
    res = FlightResult(label=f.label, kind=kind, window=(t0, t1), t=t - t0, pos=pos, ref=ref,
                       tracking=tracking(pos, ref), warnings=warnings)
    if kind == "step":
        _step(f, t, pos, ref, res)
    elif kind == "hover":
        d = np.linalg.norm(pos - ref, axis=1)
        res.hold = HoldMetrics(mean_m=float(d.mean()), max_m=float(d.max()))
    return res


def compare(flights: list[FlightSeries], reference: str = "auto") -> Comparison:
    """Judge every flight (each against its own reference) and rank them by 3D RMSE."""
    if not flights:
        raise ConfigError("compare needs at least one flight")
    results = [judge(f, reference) for f in flights]
    ranking = sorted(range(len(results)), key=lambda i: results[i].tracking.rmse_3d_m)
    return Comparison(results=results, ranking=ranking)
