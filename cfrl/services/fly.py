"""``cfrl fly helix`` and ``cfrl fly step``: test trajectories flown on a drone."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cfrl.analysis.metrics import StepMetrics, TrackingMetrics, load_step_analysis, step_response, tracking
from cfrl.config import FlightLimits
from cfrl.control.gains import MellingerGains
from cfrl.control.poly_pieces import fit_pieces
from cfrl.control.trajectories import AXES, Step
from cfrl.errors import ConfigError, FlightError
from cfrl.flight.session import Progress
from cfrl.flight.trajectory import Judged, TrajectoryFlight, fly
from cfrl.flight.uploaded import fly_uploaded
from cfrl.services.flight_run import (
    FlightContext,
    FlightResult,
    LogSpec,
    check_inside,
    command_line,
    flight_limits,
    run_flight,
)
from cfrl.services.inputs import MAX_FLIGHT_S, plan_helix, require_finite
from cfrl.services.outputs import write_with
from cfrl.services.verdict import check_threshold, rmse_verdict, step_verdict


def helix_metrics(flight: TrajectoryFlight) -> tuple[TrackingMetrics, TrackingMetrics | None]:
    """Per-axis RMSE and max error of the estimate (and of the truth) against the helix."""
    est = tracking(flight.estimate.pos, flight.estimate.ref)
    tru = None
    if flight.truth is not None and len(flight.truth):
        tru = tracking(flight.truth.pos, flight.truth.ref)
    return est, tru


def step_metrics(flight: TrajectoryFlight, step: Step) -> tuple[StepMetrics, StepMetrics | None]:
    """python-control step_info of the estimate (and truth) along the step's axis after it.

    Timed on the drone's own clock from the tick it took the step, where the drone says when
    (:meth:`TrajectoryFlight.onboard_at`): once the step has arrived the reference stands
    still, so trajectory time (the host's intent, mapped through the setpoints the drone took)
    no longer dates anything, and a drone that fell behind the wall clock and caught up would
    otherwise have its response squeezed or stretched by the host's pace."""
    at = flight.onboard_at(step.t_step)

    def one(j: Judged) -> StepMetrics:
        t, y = _after_step(j, step, at)
        y0 = step.start[step.axis]
        return step_response(t, y, y0, y0 + step.size)

    tru = one(flight.truth) if flight.truth is not None and len(flight.truth) else None
    return one(flight.estimate), tru


STEP_END_WINDOW_S = 0.5
"""The end of a step response averaged for where it ended, s (25 Lighthouse samples at 50 Hz:
its 1.5 mm noise averages out, a drift or a sag of centimetres does not)."""


def step_final_error(flight: TrajectoryFlight, step: Step) -> float:
    """Where the estimate ended along the step's axis against the step's target, m (signed:
    below a z step's target is negative): its mean over the last
    :data:`STEP_END_WINDOW_S` of the judged time, on the clock :func:`step_metrics` uses."""
    t, y = _after_step(flight.estimate, step, flight.onboard_at(step.t_step))
    end = t >= t[-1] - STEP_END_WINDOW_S
    return float(np.mean(y[end]) - (step.start[step.axis] + step.size))


def _after_step(j: Judged, step: Step, at: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Times from the step (s; onboard from tick ``at`` where known) and the position along its
    axis (m) of the samples after it; FlightError with fewer than ten."""
    t = j.t - step.t_step if at is None else j.onboard_s - at
    k = t >= 0.0
    if k.sum() < 10:
        raise FlightError("too few samples after the step to judge it")
    return t[k], j.pos[k, step.axis]


def tracking_summary(flight: TrajectoryFlight) -> dict[str, Any]:
    est, tru = helix_metrics(flight)
    out: dict[str, Any] = {**est.to_dict(), "samples": len(flight.estimate), "clock": flight.clock}
    if tru is not None:
        out["truth_rmse_m"] = tru.rmse_m
        out["truth_max_error_m"] = tru.max_error_m
        out["truth_rmse_3d_m"] = tru.rmse_3d_m
        # The estimator's own error: where the drone believed it was against where it was,
        # at the estimate's times (both series share the onboard clock).
        tr, es = flight.truth, flight.estimate
        if len(tr) > 1 and len(es):
            err = np.stack([es.pos[:, i] - np.interp(es.t, tr.t, tr.pos[:, i]) for i in range(3)], axis=1)
            out["estimate_error_rmse_m"] = {a: float(np.sqrt(np.mean(err[:, i] ** 2)))
                                            for i, a in enumerate("xyz")}
            out["estimate_error_end_m"] = {a: float(abs(err[-10:, i].mean())) for i, a in enumerate("xyz")}
    return out


def fly_helix(*, deck: str = "flow", height: float = 0.5, radius: float = 0.3, turns: float = 1.0,
              speed: float | None = None, duration: float | None = None, z0: float = 0.5,
              gains: str | MellingerGains | None = None, log: LogSpec = None, uri: str | None = None,
              setpoints: str = "shaped", rate_hz: float = 50.0, limits: FlightLimits | None = None,
              plot: Path | None = None, progress: Progress | None = None,
              live: int | None = None, log_configs: list[Path] | None = None,
              max_rmse: float | None = None, uploaded: bool = False) -> FlightResult:
    """Preflight, take off, fly the helix at constant speed, land; tracking error per axis
    from the drone's state estimate (and from ``simTruth`` when the drone offers it).

    ``speed`` m/s sets the duration from the path length; otherwise ``duration`` s (default 10,
    as ``cfrl sim fly helix``).  ``max_rmse`` m: the summary's ``verdict`` fails when the
    estimate's RMSE on any axis is above it.  ``uploaded``: the helix is written to the drone's
    trajectory memory and flown by its high-level commander (:mod:`cfrl.flight.uploaded`)
    instead of streamed; ``setpoints`` then does not apply, and a helix that does not fit the
    memory within 1 mm is refused before connecting."""
    check_threshold(max_rmse, "--max-rmse")
    lim = flight_limits(limits)
    helix = plan_helix(height=height, radius=radius, turns=turns, speed=speed, duration=duration, z0=z0,
                       limits=lim)
    check_inside(np.asarray(helix.sample(np.linspace(0, helix.duration, 100))[0]), lim, "helix",
                 f"--radius {radius:g} m, --height {height:g} m, --z0 {z0:g} m")
    pieces, fit_m = fit_pieces(helix.sample, helix.duration, "the helix") if uploaded else ([], 0.0)
    line = command_line(["fly", "helix"], {"deck": deck, "height": height, "radius": radius,
                                            "turns": turns, "speed": speed, "duration": duration,
                                            "gains": gains if isinstance(gains, str) else None,
                                            "uri": uri, "setpoints": setpoints, "log": bool(log),
                                            "uploaded": uploaded})
    holder: dict[str, TrajectoryFlight] = {}

    def body(ctx: FlightContext) -> dict[str, Any]:
        if uploaded:
            flight = fly_uploaded(ctx.session, helix, pieces, "helix")
        else:
            flight = fly(ctx.session, helix, helix.duration, "helix")
        holder["flight"] = flight
        out = {**tracking_summary(flight), "duration_s": helix.duration, "speed_m_s": helix.speed}
        out["uploaded"] = ({"pieces": len(pieces), "fit_error_m": fit_m, "start": flight.planner_start}
                           if uploaded else None)
        return out

    summary = run_flight(command="fly helix", command_line=line, uri=uri, deck=deck, gains=gains,
                         log=log, limits=lim, progress=progress, setpoints=setpoints, rate_hz=rate_hz,
                         body=body, trajectory="helix", outputs=[(plot, "plot")], live=live,
                         log_configs=log_configs)
    summary["verdict"] = rmse_verdict(summary["rmse_m"], max_rmse)
    flight = holder.get("flight")
    if plot is not None and flight is not None:
        summary["plot"] = str(_plot(flight, Path(plot), f"helix, {deck} deck ({summary['uri']})"))
    return FlightResult(summary=summary, flight=flight)


def plan_step(*, axis: str, size: float, z0: float, settle_s: float, duration: float) -> Step:
    """The report's step test, checked (ConfigError): hover at (0, 0, ``z0``) m for
    ``settle_s`` s, then a step of ``size`` m along ``axis`` judged ``duration`` s after it."""
    require_finite(size=size, z0=z0, settle=settle_s, duration=duration)
    if axis not in AXES:
        raise ConfigError(f"axis must be x, y or z, got {axis!r}")
    if size == 0 or abs(size) > 1.0:
        raise ConfigError("step size must be non-zero and at most 1 m")
    if settle_s < 0.5:
        raise ConfigError(f"--settle {settle_s:g}: the step needs at least 0.5 s to settle")
    if duration < 1.0:
        raise ConfigError(f"--duration {duration:g}: the step needs at least 1 s after the step")
    if settle_s + duration > MAX_FLIGHT_S:
        raise ConfigError(f"--settle {settle_s:g} s and --duration {duration:g} s: the step test would fly "
                          f"{settle_s + duration:.3g} s; at most {MAX_FLIGHT_S:g} s (a battery's worth)")
    if (z0 + size if axis == "z" else z0) < 0.2:
        raise ConfigError(f"the step would take the drone below 0.2 m (--axis {axis}, --size {size:g} m, "
                          f"--z0 {z0:g} m)")
    return Step(start=(0.0, 0.0, z0), axis=AXES[axis], size=size, t_step=settle_s,
                duration=settle_s + duration)


def fly_step(*, axis: str = "z", size: float = 0.5, deck: str = "flow", z0: float = 0.5,
             settle_s: float = 2.0, duration: float = 4.0, gains: str | MellingerGains | None = None,
             log: LogSpec = None, uri: str | None = None, setpoints: str = "shaped",
             rate_hz: float = 50.0, limits: FlightLimits | None = None,
             progress: Progress | None = None, live: int | None = None,
             log_configs: list[Path] | None = None, max_rmse: float | None = None) -> FlightResult:
    """The report's step test flown: hover at (0, 0, z0), step ``size`` m along ``axis``;
    rise time, settling time, overshoot and peak (python-control's step_info) from the
    drone's estimate (and truth, on the simulator), and the tracking RMSE against the step
    reference (``max_rmse`` m: the summary's ``verdict`` fails above it on any axis)."""
    check_threshold(max_rmse, "--max-rmse")
    step = plan_step(axis=axis, size=size, z0=z0, settle_s=settle_s, duration=duration)
    lim = flight_limits(limits)
    end = np.array(step.start)
    end[step.axis] += size
    shape = f"--axis {axis}, --size {size:g} m, --z0 {z0:g} m"
    check_inside(np.stack([np.array(step.start), end]), lim, "step", shape)
    load_step_analysis()
    line = command_line(["fly", "step"], {"axis": axis, "size": size, "deck": deck,
                                           "gains": gains if isinstance(gains, str) else None,
                                           "uri": uri, "setpoints": setpoints, "log": bool(log)})
    holder: dict[str, TrajectoryFlight] = {}

    def body(ctx: FlightContext) -> dict[str, Any]:
        flight = fly(ctx.session, step, step.duration, f"step {size:+g} m along {axis}")
        holder["flight"] = flight
        est, tru = step_metrics(flight, step)
        track = tracking(flight.estimate.pos, flight.estimate.ref)
        out: dict[str, Any] = {**est.to_dict(), "axis": axis, "size_m": size, "clock": flight.clock,
                               "final_error_m": step_final_error(flight, step),
                               "rmse_m": track.rmse_m, "max_error_m": track.max_error_m}
        if tru is not None:
            out["truth"] = tru.to_dict()
        return out

    summary = run_flight(command="fly step", command_line=line, uri=uri, deck=deck, gains=gains,
                         log=log, limits=lim, progress=progress, setpoints=setpoints, rate_hz=rate_hz,
                         body=body, trajectory="step", live=live, log_configs=log_configs)
    summary["verdict"] = step_verdict(summary, max_rmse)
    return FlightResult(summary=summary, flight=holder.get("flight"))


def _plot(flight: TrajectoryFlight, out: Path, title: str) -> Path:
    from types import SimpleNamespace

    from cfrl.analysis.plots import plot_tracking

    traces = {"estimate": SimpleNamespace(t=flight.estimate.t, pos=flight.estimate.pos,
                                          ref=flight.estimate.ref)}
    if flight.truth is not None and len(flight.truth):
        traces["truth"] = SimpleNamespace(t=flight.truth.t, pos=flight.truth.pos, ref=flight.truth.ref)
    return write_with(out, lambda tmp: plot_tracking(traces, tmp, title=title), "plot")
