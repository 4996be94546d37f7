"""``cfrl fleet fly helix`` and ``cfrl fleet fly step``: every enabled drone of a fleet file
flies the helix, or the report's step test, where it stands, all started together.

This module holds the plans (the trajectory each drone flies and how its flight is judged, on
its own clock, as ``cfrl fly helix`` and ``cfrl fly step`` judge one); the fleet flight itself
(pre-flight separation check, start line, shared abort, separation guard, one MCAP) is
:mod:`cfrl.services.fleet_engine`'s.  ``cfrl fleet land`` is :mod:`cfrl.services.fleet_land`.
A log's default path is ``flight_logs/<UTC stamp>-fleet-fly-<helix|step>.mcap``; read one drone
out of it with ``read_flight(path, drone=NAME)``, ``cfrl logs info --drone`` and
``cfrl compare-logs --drone``.  SI units: m, s.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from cfrl.analysis.metrics import load_step_analysis, tracking
from cfrl.config import FlightLimits
from cfrl.control.poly_pieces import Piece, fit_pieces
from cfrl.control.trajectories import Helix, Step
from cfrl.fleet.fleetfile import load_fleet
from cfrl.flight.fleet_sync import START_WAIT_S, StartLine
from cfrl.flight.trajectory import TrajectoryFlight
from cfrl.flight.uploaded import fly_uploaded
from cfrl.services.fleet_engine import (
    DEFAULT_MIN_SEPARATION_M,
    ERRORS,
    DronePlan,
    FleetRun,
    FleetSpec,
    SeparationGuard,
    _code,
    _line,
    arm_span_m,
    check_fleet_log,
    check_options,
    check_separation,
    fleet_plans,
    fly_fleet,
    raise_if_fleet_failed,
)
from cfrl.services.flight_run import (
    FlightContext,
    LogSpec,
    check_log,
    command_line,
    flight_limits,
    gains_ref,
)
from cfrl.services.fly import plan_step, step_final_error, step_metrics, tracking_summary
from cfrl.services.inputs import plan_helix
from cfrl.services.verdict import check_threshold, step_verdict

Progress = Callable[[str, float | None], None]


def _prepare(fleet_file: str | Path, traj: Helix | Step, what: str, shape: str, words: list[str],
             options: dict[str, Any], spec: FleetSpec, *, deck: str, gains: str | None, log: LogSpec,
             sep: float, on_abort: str, setpoints: str, rate_hz: float, lim: FlightLimits,
             max_rmse: float | None) -> FleetRun:
    """Everything refused before any link: the fleet file, each drone's plan inside the
    geofence, the gain set, the log, then the planned separation (PreflightError, exit 5)."""
    fleet = load_fleet(fleet_file)
    if gains is not None:
        gains_ref(gains)  # a bad set is refused once, before any link
    path = check_log(log, " ".join(words))
    plans = fleet_plans(fleet, traj, deck, path, lim, what, shape)
    fleet_bytes = check_fleet_log(fleet, plans, path)
    closest = check_separation(plans, sep, what)
    line = command_line(words, {"fleet": str(fleet_file), "deck": deck, **options, "gains": gains,
                                "min_separation": sep, "on_abort": on_abort, "setpoints": setpoints,
                                "log": bool(log)})
    return FleetRun(spec, fleet, plans, line, deck, gains, path, fleet_bytes, sep, on_abort, setpoints,
                    rate_hz, lim, max_rmse, planned_closest_m=closest)


def fleet_fly_helix(fleet_file: str | Path, *, deck: str = "lighthouse", height: float = 0.5,
                    radius: float = 0.3, turns: float = 1.0, speed: float | None = None,
                    duration: float | None = None, z0: float = 0.5, gains: str | None = None,
                    log: LogSpec = None, min_separation: float | None = None,
                    on_abort: str = "land", setpoints: str = "shaped", rate_hz: float = 50.0,
                    max_rmse: float | None = None, limits: FlightLimits | None = None,
                    progress: Progress | None = None, live: int | None = None,
                    uploaded: bool = False) -> dict[str, Any]:
    """Every enabled drone flies the helix (see :mod:`cfrl.services.fleet_engine`), all started
    together; each judged as ``cfrl fly helix`` judges one (tracking RMSE per axis).
    ``uploaded``: each drone's helix is written to its trajectory memory and flown by its own
    planner on its own clock (:mod:`cfrl.flight.uploaded`), the drones waiting at the start
    line unfed (their planners hold them) and started at one host instant.

    Refused before any link (ConfigError): a bad fleet file, deck, helix, threshold,
    ``min_separation`` (m, >= 0; 0 turns the guard and the pre-flight check off; default
    :data:`DEFAULT_MIN_SEPARATION_M`), ``on_abort``, gain set, URI option or log path (the one
    fleet log's file; its drone names must make distinct topic prefixes); drones standing or
    flying their helices closer than ``min_separation`` (PreflightError).  The summary has a row
    per drone (RMSE, verdict, its start's offset from the first drone's, its outcome) and, when
    any drone failed, ``failure`` (``exit_code`` and one ``message``), which
    :func:`raise_if_fleet_failed` raises; ``log_error``: the fleet log's write failure, if any.
    ``live``: a port for the Foxglove live view of every drone in one scene (``live`` in the
    summary: its URL)."""
    lim = flight_limits(limits)
    sep = check_options(deck, on_abort, min_separation, setpoints, lim)
    check_threshold(max_rmse, "--max-rmse")
    helix = plan_helix(height=height, radius=radius, turns=turns, speed=speed, duration=duration, z0=z0,
                       limits=lim)

    pieces: dict[str, tuple[list[Piece], float]] = {}

    def judge(ctx: Any, flight: TrajectoryFlight, plan: DronePlan) -> dict[str, Any]:
        fit = pieces.get(plan.drone.name)
        return {**tracking_summary(flight), "duration_s": plan.traj.duration,
                "speed_m_s": helix.speed,
                "uploaded": ({"pieces": len(fit[0]), "fit_error_m": fit[1], "start": flight.planner_start}
                             if fit else None)}

    def fly_own(ctx: FlightContext, plan: DronePlan, line_up: StartLine, name: str) -> TrajectoryFlight:
        return fly_uploaded(ctx.session, plan.traj, pieces[name][0], "helix",  # type: ignore[arg-type]
                            ready=lambda s, start: line_up.wait_in_hover(name, s, START_WAIT_S))

    spec = FleetSpec("fleet fly helix", "helix", "helix", judge,
                     lambda p: {"helix_center": list(p.traj.center)},  # type: ignore[union-attr]
                     ("samples", "truth_rmse_m", "speed_m_s", "duration_s", "uploaded"),
                     fly=fly_own if uploaded else None)
    run = _prepare(fleet_file, helix, "helix",
                   f"--radius {radius:g} m, --height {height:g} m, --z0 {z0:g} m",
                   ["fleet", "fly", "helix"],
                   {"height": height, "radius": radius, "turns": turns, "speed": speed,
                    "duration": duration, "uploaded": uploaded}, spec, deck=deck, gains=gains, log=log,
                   sep=sep, on_abort=on_abort, setpoints=setpoints, rate_hz=rate_hz, lim=lim,
                   max_rmse=max_rmse)
    if uploaded:  # before any link: a helix that does not fit is refused for the whole fleet
        for p in run.plans:
            pieces[p.drone.name] = fit_pieces(p.traj.sample, p.traj.duration, f"the helix of {p.drone.name}")
    run.live = live
    return fly_fleet(run, progress)


STEP_KEYS = ("rise_time_s", "settling_time_s", "overshoot", "peak", "axis", "size_m", "samples",
             "final_error_m", "truth")


def fleet_fly_step(fleet_file: str | Path, *, axis: str = "z", size: float = 0.5,
                   deck: str = "lighthouse", z0: float = 0.5, settle_s: float = 2.0,
                   duration: float = 4.0, gains: str | None = None, log: LogSpec = None,
                   min_separation: float | None = None, on_abort: str = "land",
                   setpoints: str = "shaped", rate_hz: float = 50.0, max_rmse: float | None = None,
                   limits: FlightLimits | None = None, progress: Progress | None = None,
                   live: int | None = None) -> dict[str, Any]:
    """Every enabled drone flies the report's step test (``cfrl fly step``'s: hover at z0,
    step ``size`` m along ``axis`` after ``settle_s`` s, judged ``duration`` s after it) moved
    to where it stands, all started together through the start line, so every drone steps at
    the same instant.  Each drone is judged on its own clock as ``cfrl fly step`` judges one:
    rise time, settling time, overshoot and peak (python-control's step_info) along the axis,
    and the tracking RMSE against its step reference (``max_rmse`` m: its verdict).  Refusals,
    the abort, the guard, ``live`` and the summary are :func:`fleet_fly_helix`'s."""
    lim = flight_limits(limits)
    sep = check_options(deck, on_abort, min_separation, setpoints, lim)
    check_threshold(max_rmse, "--max-rmse")
    load_step_analysis()
    step = plan_step(axis=axis, size=size, z0=z0, settle_s=settle_s, duration=duration)

    def judge(ctx: Any, flight: TrajectoryFlight, plan: DronePlan) -> dict[str, Any]:
        traj: Step = plan.traj  # type: ignore[assignment]
        est, tru = step_metrics(flight, traj)  # about its own start, on its own clock
        track = tracking(flight.estimate.pos, flight.estimate.ref)
        return {**est.to_dict(), "axis": axis, "size_m": size, "clock": flight.clock,
                "samples": len(flight.estimate), "final_error_m": step_final_error(flight, traj),
                "rmse_m": track.rmse_m,
                "max_error_m": track.max_error_m, "truth": tru.to_dict() if tru is not None else None}

    spec = FleetSpec("fleet fly step", "step", f"step {size:+g} m along {axis}", judge,
                     lambda p: {"step_start": list(p.traj.start)},  # type: ignore[union-attr]
                     STEP_KEYS, verdict=lambda r: step_verdict(r, max_rmse))
    run = _prepare(fleet_file, step, "step", f"--axis {axis}, --size {size:g} m, --z0 {z0:g} m",
                   ["fleet", "fly", "step"],
                   {"axis": axis, "size": size, "z0": z0, "settle": settle_s, "duration": duration},
                   spec, deck=deck, gains=gains, log=log, sep=sep, on_abort=on_abort,
                   setpoints=setpoints, rate_hz=rate_hz, lim=lim, max_rmse=max_rmse)
    run.live = live
    return fly_fleet(run, progress)


__all__ = ["DEFAULT_MIN_SEPARATION_M", "ERRORS", "DronePlan", "SeparationGuard", "_code", "_line",
           "arm_span_m", "fleet_fly_helix", "fleet_fly_step", "raise_if_fleet_failed"]
