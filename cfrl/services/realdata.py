"""Real-flight jobs: ``cfrl logs import``, ``cfrl sim replay``, ``cfrl sim calibrate``.

Replays through the simulated Crazyflie live in :mod:`cfrl.services.realdata_link` (cflib,
via :mod:`cfrl.flight`); the rest needs no link.

Each function takes paths and names, does its work through :mod:`cfrl.realdata`,
:mod:`cfrl.sim` and :mod:`cfrl.telemetry`, and returns a :class:`RealDataReport` whose
``summary`` is the ``--json`` object.  Inputs may be real-flight files (NanoBench CSV,
cfclient log folder) or cfrl flight logs (``.mcap``, e.g. written by ``cfrl logs import``).
"""

from __future__ import annotations

import shlex
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.stabilizer import KERNEL_CONTROLLERS
from cfrl.errors import ConfigError, LogFileError
from cfrl.realdata import FORMATS, RealFlight, load_flight
from cfrl.realdata.estimate_error import has_estimate_error, logged_estimate_error, mount_deg, mount_offset
from cfrl.realdata.nanobench import metadata_path
from cfrl.realdata.quality import FlightIssue, Window, check_flight, corrupt, judged_window
from cfrl.services.inputs import require_at_most, require_in
from cfrl.services.outputs import check_folder, check_output, write_with
from cfrl.services.realdata_gap import Gap, sim_to_real_gap
from cfrl.sim.models import NamedModel, load_named, model_sha256, save_model
from cfrl.sim.replay import ReplayTrace, replay_flight

MAX_ROUNDS = 20
"""The most ``sim calibrate --rounds`` (default 4): each round narrows every parameter's grid
around the best point, so by then the grid is finer than any flight can tell."""

IMPORT_DIR = Path("flight_logs")
"""Where ``cfrl logs import`` writes when no ``--out`` is given."""
STATE_SOURCES = ("truth", "estimate")

Progress = Callable[[int, int], None]


@dataclass
class RealDataReport:
    """A job's ``--json`` ``summary`` and what it computed (for plots and tests): ``flights``
    and, for calibration, ``traces["before"]``/``["after"]`` in the same order."""

    summary: dict[str, Any]
    flights: list[RealFlight] = field(default_factory=list)
    traces: dict[str, Any] = field(default_factory=dict)


def load_real(path: str | Path, fmt: str | None = None) -> RealFlight:
    """A real flight from a NanoBench CSV, a cfclient folder or a cfrl ``.mcap`` log."""
    p = Path(path)
    if fmt == "mcap" or (fmt is None and p.suffix.lower() == ".mcap"):
        from cfrl.services.realdata_mcap import flight_from_log
        from cfrl.telemetry.reader import read_flight

        return flight_from_log(read_flight(p))
    if fmt is not None and fmt not in FORMATS:
        raise ConfigError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return load_flight(p, fmt)


def _gap(flight: RealFlight, trace: ReplayTrace, window: str = "manoeuvre") -> Gap:
    w = judged_window(flight, window)
    return sim_to_real_gap(flight.t, flight.truth.pos, trace.pos, flight.setpoint.pos, w.mask)


def _real_tracking(flight: RealFlight, window: str = "manoeuvre") -> dict[str, Any]:
    from cfrl.analysis.metrics import tracking

    m = judged_window(flight, window).mask
    return tracking(flight.truth.pos[m], flight.setpoint.pos[m]).to_dict()


def vet(flight: RealFlight, allow_corrupt: bool = False) -> list[FlightIssue]:
    """The flight's issues (:func:`cfrl.realdata.check_flight`); a corrupt flight raises
    LogFileError unless ``allow_corrupt``, in which case its issues are only reported."""
    issues = check_flight(flight)
    bad = corrupt(issues)
    if bad and not allow_corrupt:
        raise LogFileError(f"{flight.name}: corrupt flight: " + "; ".join(i.message for i in bad)
                           + " (--allow-corrupt to use it anyway)")
    return issues


def _windows(flight: RealFlight, window: str) -> dict[str, Any]:
    w: Window = judged_window(flight, window)
    return w.to_dict()


# -- cfrl logs import ------------------------------------------------------------------------

def import_log(path: str | Path, fmt: str | None = None, out: str | Path | None = None,
               state: str = "truth", allow_corrupt: bool = False,
               overwrite: bool = False) -> RealDataReport:
    """Convert a real flight file into a cfrl flight log (MCAP).

    An existing ``out`` (or default destination) is refused unless ``overwrite``: a log
    already there, an earlier import or a flight, is not replaced without a word.

    ``state`` picks what ``/cf/state`` holds: ``truth`` (motion capture when the file has it,
    else the estimate) or ``estimate`` (the onboard state estimate, as a cfrl flight records).
    """
    from cfrl.services.realdata_mcap import write_flight_log

    if state not in STATE_SOURCES:
        raise ConfigError(f"state must be one of {', '.join(STATE_SOURCES)}, got {state!r}")
    check_output(out, "--out", overwrite=overwrite)
    flight = load_flight(path, fmt)
    issues = vet(flight, allow_corrupt)
    if state == "estimate" and flight.estimate is not None:
        flight.truth, flight.truth_source = flight.estimate, "estimate"
    dest = Path(out) if out is not None else IMPORT_DIR / f"{flight.name}.mcap"
    check_output(dest, "--out", overwrite=overwrite)
    meta = flight.metadata
    info: dict[str, Any] = {
        "command": shlex.join(["cfrl", "logs", "import", str(path), "--format", flight.fmt]),
        "source": f"{flight.fmt}:{flight.source}", "source_sha256": flight.sha256,
        "source_format": flight.fmt, "trajectory": meta.get("trajectory_type", ""),
        "controller_hint": meta.get("controller_hint", ""),
        "controller_from": meta.get("controller_from", ""), "uri": "", "deck": "",
        "issues": ", ".join(i.code for i in issues),
        "imported_from": Path(flight.source).name}
    for k in ("crazyflie_id", "firmware_version", "trajectory_id", "recording_start_utc",
              "battery_voltage_start", "battery_voltage_end", "start_time_from"):
        if k in meta:
            info[f"source.{k}"] = meta[k]
    attachments: dict[str, bytes] = {}
    mp = metadata_path(Path(flight.source))
    if flight.fmt == "nanobench" and mp.is_file():
        attachments[mp.name] = mp.read_bytes()
    got: dict[str, dict[str, int]] = {}

    def write(tmp: Path) -> None:  # whole or not at all: a temporary file renamed into place
        got["counts"] = write_flight_log(flight, tmp, info, attachments, onboard_ms=flight.onboard_ms)

    write_with(dest, write, "--out")
    counts = got["counts"]
    first, last = flight.setpoint.window
    summary = {"command": "logs import", "source": str(path), "format": flight.fmt, "out": str(dest),
               "name": flight.name, "samples": len(flight), "duration_s": flight.duration_s,
               "flight_window_s": [float(flight.t[first]), float(flight.t[last - 1])],
               "manoeuvre_window_s": judged_window(flight).span_s,
               "state_source": flight.truth_source, "controller_hint": info["controller_hint"],
               "controller_from": info["controller_from"],
               "trajectory": info["trajectory"], "messages": int(sum(counts.values())),
               "channels": len(counts), "real_tracking": _real_tracking(flight),
               "issues": [i.to_dict() for i in issues]}
    return RealDataReport(summary=summary, flights=[flight])


# -- cfrl sim replay (fast path) -------------------------------------------------------------

def _controller(flight: RealFlight, controller: str | None) -> str:
    c = controller or flight.metadata.get("controller_hint") or "pid"
    if c not in KERNEL_CONTROLLERS:
        raise ConfigError(f"unknown controller {c!r}; choose pid or mellinger")
    return c


def _gains(spec: str | MellingerGains | None) -> tuple[str, MellingerGains, str]:
    if spec is None:
        return "firmware", FIRMWARE_DEFAULTS, FIRMWARE_DEFAULTS.sha256()
    if isinstance(spec, MellingerGains):
        return "custom", spec, spec.sha256()
    from cfrl.rl.common.registry import resolve_gains

    return resolve_gains(spec)


def _model_info(named: NamedModel) -> dict[str, Any]:
    return {"model": named.name, "model_sha256": model_sha256(named.model),
            "aero": {"ground_effect": named.aero.ground_effect, "drag": named.aero.drag},
            "effects": named.effects.to_dict()}


def _estimate_track(flight: RealFlight, folder: Path) -> Path:
    """The flight's own estimate error as a track file for the simulated Crazyflie (time zero
    at its first active setpoint, as the link replay sends it; :mod:`cfrl.firmware.estimate_track`)."""
    from cfrl.firmware.estimate_track import EstimateTrack

    e = logged_estimate_error(flight)
    first, _ = flight.setpoint.window
    return EstimateTrack(flight.t - flight.t[first], e.pos, e.vel, e.att).save(folder / "estimate_error.npz")


def _link_uri(uri: str | None, named: NamedModel, flight: RealFlight | None = None,
              estimate_track: Path | None = None) -> str:
    """The simulated Crazyflie a link replay flies: ``uri`` (default Lighthouse) with the
    model, its battery where the real one stood, and the flight's estimate-error track."""
    from cfrl.services.realdata_link import DEFAULT_URI

    base = uri or DEFAULT_URI
    extra = []
    if named.name != "cf2x":
        extra.append(f"model={named.name}")
        if named.effects.battery and flight is not None and flight.vbat is not None and "vbat=" not in base:
            # the simulated battery starts where the real one stood before take-off
            first, _ = flight.setpoint.window
            rest = float(np.clip(np.mean(flight.vbat[:max(first, 1)]), 3.3, 4.2))
            extra.append(f"vbat={rest:.2f}")
    if estimate_track is not None:
        extra.append(f"estimate_error={estimate_track}")
    if not extra:
        return base
    return f"{base}{'&' if '?' in base else '?'}{'&'.join(extra)}"


def replay(path: str | Path, controller: str | None = None, gains: str | MellingerGains | None = None,
           model: str = "cf2x", out: str | Path | None = None, fast: bool = False,
           uri: str | None = None, seconds: float | None = None,
           progress: Progress | None = None, window: str = "manoeuvre",
           allow_corrupt: bool = False, estimate_error: bool = False,
           overwrite: bool = False) -> RealDataReport:
    """Fly a real flight's setpoints in simulation and measure the sim-to-real gap.

    By default through the simulated Crazyflie over cflib (real time, as a drone receives
    them; ``uri`` a ``sim://`` URI); ``fast`` flies them on the numpy path instead (no
    CRTP, seconds for a whole flight).  ``seconds`` replays only the flight's first seconds.
    The gap is judged over ``window`` (:func:`cfrl.realdata.judged_window`: ``manoeuvre``,
    ``flight`` or ``A:B`` s); the summary's ``window`` names the window judged, and where the
    flight shows no manoeuvre (one that ends in the air) ``manoeuvre`` judges the whole flight
    and ``warnings`` says so.  A corrupt flight raises LogFileError unless ``allow_corrupt``.
    The simulated flight is written as a log to ``out`` when given (an existing file only
    with ``overwrite``).  ``estimate_error`` has
    the simulated controller see the flight's own estimate error
    (:func:`cfrl.realdata.estimate_error.logged_estimate_error`; through the link a track file the simulated
    Crazyflie reads, :mod:`cfrl.firmware.estimate_track`).
    """
    from cfrl.realdata.flight import head

    if overwrite and out is None:
        raise ConfigError("--overwrite replaces a --log file; give --log too")
    check_output(out, "--log", overwrite=overwrite)
    flight = load_real(path)
    issues = vet(flight, allow_corrupt)
    if seconds is not None:
        # checked against the flight before anything flies: a slice longer than the flight
        # (1e300, inf) is no slice, and the whole flight is what leaving the option out gives
        span = float(flight.t[-1] - flight.t[0])
        require_in("--seconds", seconds, 0.0, span, "s (the length of the flight)", lo_open=True)
        flight = head(flight, seconds)
    judged_window(flight, window)  # a window that judges nothing is refused before the replay flies
    ctrl = _controller(flight, controller)
    gid, g, gsha = _gains(gains)
    named = load_named(model)
    extra: dict[str, Any] = {}
    if fast:
        trace = replay_flight(flight, [named.model], ctrl, g, named.aero, progress,
                              effects=[named.effects], estimate_error=estimate_error).single()
    else:
        from cfrl.services.realdata_link import replay_via_link

        with tempfile.TemporaryDirectory(prefix="cfrl-esterr-") as tmp:
            track = _estimate_track(flight, Path(tmp)) if estimate_error else None
            lr = replay_via_link(flight, ctrl, g, gid, _link_uri(uri, named, flight, track),
                                 progress=progress)
        trace = lr.trace
        extra = {"uri": lr.uri, "setpoints_sent": lr.setpoints_sent, "late_max_ms": lr.late_max_ms,
                 "late_median_ms": lr.late_median_ms, "sent_span_s": lr.sent_span_s,
                 "host_span_s": lr.host_span_s,
                 "state_samples": lr.state_samples, "estimate_error_rms_m": lr.estimate_error_rms_m,
                 "converge_s": lr.converge_s}
    gap = _gap(flight, trace, window)
    judged = _windows(flight, window)
    summary: dict[str, Any] = {"command": "sim replay", "log": str(path), "path": "fast" if fast else "link",
                               "controller": ctrl,
                               "controller_from": "--controller" if controller else
                               flight.metadata.get("controller_from", "default"),
                               "window": judged,
                               "warnings": [judged["warning"]] if judged["warning"] else [],
                               "issues": [i.to_dict() for i in issues],
                               "gains": gid if ctrl == "mellinger" else None,
                               "gains_sha256": gsha if ctrl == "mellinger" else None,
                               **_model_info(named), "seconds": seconds, **extra,
                               "estimate_error": estimate_error,
                               "estimate_error_available": has_estimate_error(flight),
                               "gap": gap.to_dict()}
    if estimate_error:
        # the attitude offset taken out as a mount offset: shown, as a fit would show a value
        deg = mount_deg(mount_offset(flight))
        summary["estimate_mount_offset_deg"] = None if deg is None else [round(v, 3) for v in deg]
    if out is not None:
        summary["out"] = str(write_replay_log(flight, trace, out, summary))
    return RealDataReport(summary=summary, flights=[flight], traces={"sim": trace})


def write_replay_log(flight: RealFlight, trace: ReplayTrace, out: str | Path,
                     summary: dict[str, Any]) -> Path:
    """Record a replay as a cfrl flight log: the same setpoints and host times as the real
    flight, the simulated state (in the real flight's frame) and, from the fast path, the
    simulated motor commands as the ``motor`` block."""
    from cfrl.realdata.flight import Attitude
    from cfrl.services.realdata_mcap import write_flight_log

    sim = RealFlight(name=f"{flight.name}-sim", fmt="sim", source=flight.source, sha256=flight.sha256,
                     t=flight.t, start_unix=flight.start_unix,
                     truth=Attitude(trace.pos, trace.vel, trace.quat), truth_source="sim",
                     setpoint=flight.setpoint,
                     raw={f"motor.m{i + 1}": np.rint(trace.pwm[:, i]) for i in range(4)}
                     if summary["path"] == "fast" else {})
    meta = {"command": shlex.join(["cfrl", "sim", "replay", str(summary["log"])]),
            "source": "sim", "uri": summary.get("uri", ""),
            "trajectory": flight.metadata.get("trajectory_type", ""),
            "replay_of": flight.source, "replay_of_sha256": flight.sha256,
            "controller": summary["controller"], "gains_id": summary.get("gains") or "",
            "gains_sha256": summary.get("gains_sha256") or "", "model": summary["model"],
            "model_sha256": summary["model_sha256"], "replay_path": summary["path"],
            "replayed_utc": datetime.now(UTC).isoformat()}
    return write_with(Path(out), lambda tmp: write_flight_log(sim, tmp, meta), "--log")


# -- cfrl sim calibrate ----------------------------------------------------------------------

EFFECT_SWITCHES = ("battery", "compensation", "trim", "thrust_curve")
"""Effects ``cfrl sim calibrate --effects`` can switch on (see :mod:`cfrl.sim.effects`)."""


def identified_effects(flights: Sequence[RealFlight], masks: Sequence[np.ndarray],
                       switches: Sequence[str]) -> tuple[Any, dict[str, Any]]:
    """The effects switched on, with the motor trim identified from ``flights`` (the inverse
    of each motor's mean command relative to the four, averaged over the flights), and what
    the data say of each effect per flight (drag, battery, trim, saturation, thrust curve).
    ``thrust_curve`` flies the firmware 2025.12 generation: its cubic compensation and the
    thrust-stand curve as the rotors' thrust, scaled by the median over the flights of
    :func:`~cfrl.realdata.identify.thrust_curve_fit` (for the CF2X airframe's mass)."""
    from cfrl.realdata import identify
    from cfrl.sim.effects import Effects

    unknown = sorted(set(switches) - set(EFFECT_SWITCHES))
    if unknown:
        raise ConfigError(f"unknown effect(s) {', '.join(unknown)}; choose from {', '.join(EFFECT_SWITCHES)}")
    from cfrl.model import DEFAULT_MODEL

    per: dict[str, Any] = {}
    trims, curve_ks = [], []
    for f, m in zip(flights, masks, strict=True):
        if f.motors is None or f.vbat is None:
            continue
        ratio = identify.motor_trim(f, m)
        trims.append([1.0 / r for r in ratio])
        tc = identify.thrust_curve_fit(f, m)
        curve_ks.append(tc.k(DEFAULT_MODEL.mass))
        per[f.name] = {"drag": identify.drag_fit(f, m).to_dict(),
                       "battery": identify.battery_fit(f, m).to_dict(),
                       "motor_command_ratio": ratio, "saturation": identify.saturation(f, m),
                       "thrust_curve": tc.to_dict()}
    kw: dict[str, Any] = {"battery": "battery" in switches, "compensation": "compensation" in switches}
    if "thrust_curve" in switches:
        if not curve_ks:
            raise ConfigError("the thrust curve needs flights with motor commands and battery voltage")
        kw["compensation_curve"] = "cubic"
        kw["thrust_curve_k"] = float(np.median(curve_ks))
    if "trim" in switches:
        if not trims:
            raise ConfigError("the motor trim needs flights with motor commands and battery voltage")
        t = np.mean(trims, axis=0)
        kw["motor_trim"] = tuple(float(x) for x in t / t.mean())
    return Effects(**kw), per

def calibrate(paths: Sequence[str | Path], name: str, params: Sequence[str] | None = None,
              holdout: Sequence[str | Path] = (), controller: str | None = None, rounds: int = 4,
              points: int = 5, progress: Progress | None = None, gains: str | MellingerGains | None = None,
              window: str = "manoeuvre", force: bool = False,
              allow_corrupt: bool = False, effects: Sequence[str] = (),
              ranges: dict[str, tuple[float, float]] | None = None,
              estimate_error: bool = False) -> RealDataReport:
    """Fit a named model to the flights in ``paths`` and save it; report the gap before and
    after on those flights and on the ``holdout`` flights.

    Each flight flies with its own controller (told from its data, or ``controller`` for
    all); Mellinger flights with ``gains``.  The objective and the gaps are judged over
    ``window``.  An existing model ``name`` is replaced only with ``force`` (checked before
    any fitting), as are ``rounds`` and ``points`` (:func:`cfrl.sim.calibrate.check_grid`).  A
    fitted value at the end of its range, or whose uncertainty interval reaches a bound, is
    reported in ``warnings`` (:func:`cfrl.sim.calibrate.range_warnings`): the optimum may lie
    beyond it.  ``effects`` switches on identified effects
    (:data:`EFFECT_SWITCHES`: ``battery``, ``compensation``, ``trim``, ``thrust_curve``) for
    the candidates; the motor trim and the thrust curve's scale are identified from the
    fitted flights' data (:mod:`cfrl.realdata.identify`).
    Each fitted value comes with its uncertainty, the range within 5 % of the best objective.
    """
    from cfrl.sim.calibrate import DEFAULT_FIT, PARAMS, check_grid, fit, range_warnings
    from cfrl.sim.models import check_new

    require_at_most("--rounds", rounds, MAX_ROUNDS, "(each flies every grid point through every flight)")
    check_grid(rounds, points)  # before any work
    check_new(name, force=force)
    from cfrl.sim.models import models_dir

    check_folder(models_dir(), "models folder")  # before any fitting
    if not paths:
        raise ConfigError("calibration needs at least one flight to fit")
    fitted = [load_real(p) for p in paths]
    held = [load_real(p) for p in holdout]
    issues = {f.name: [i.to_dict() for i in vet(f, allow_corrupt)] for f in fitted + held}
    ctrl_fit = [_controller(f, controller) for f in fitted]
    ctrl_held = [_controller(f, controller) for f in held]
    gid, g, gsha = _gains(gains)
    masks = [judged_window(f, window).mask for f in fitted]
    for f in held:  # before the fit, which takes minutes: the held-out flights are judged there too
        judged_window(f, window)
    plist = tuple(params or DEFAULT_FIT)
    eff, identified = identified_effects(fitted, masks, effects)
    res = fit(fitted, params=plist, controller=ctrl_fit, gains=g, rounds=rounds,
              points=points, progress=progress, masks=masks, effects=eff, ranges=ranges,
              estimate_error=estimate_error)
    from cfrl.sim.calibrate import effects_for

    model_eff = effects_for(res.values, eff)
    base = load_named("cf2x")
    rows_fit = [{"flight": f.name, "controller": c, "before": _gap(f, b, window).to_dict(),
                 "after": _gap(f, a, window).to_dict()}
                for f, c, b, a in zip(fitted, ctrl_fit, res.before_traces, res.best_traces, strict=True)]
    rows_held = []
    held_traces: list[tuple[ReplayTrace, ReplayTrace]] = []
    for f, c in zip(held, ctrl_held, strict=True):
        before = replay_flight(f, [base.model], c, g, aero=base.aero).single()
        after = replay_flight(f, [res.model], c, g, aero=res.aero, effects=[model_eff],
                              estimate_error=estimate_error).single()
        held_traces.append((before, after))
        rows_held.append({"flight": f.name, "controller": c, "before": _gap(f, before, window).to_dict(),
                          "after": _gap(f, after, window).to_dict()})
    span = {p: (ranges or {}).get(p, (PARAMS[p].lo, PARAMS[p].hi)) for p in plist}
    warnings = range_warnings({p: res.values[p] for p in plist}, {p: res.interval(p) for p in plist}, span)
    ctrls = sorted(set(ctrl_fit + ctrl_held))
    info = {"base": "cf2x", "fitted": res.values, "params": list(res.params),
            "controller": ctrls[0] if len(ctrls) == 1 else ctrls,
            "gains": gid if "mellinger" in ctrls else None,
            "gains_sha256": gsha if "mellinger" in ctrls else None, "window": window,
            "objective": f"mean 3D path RMS difference over the flights' {window} window, m",
            "objective_before_m": res.before.objective_m, "objective_after_m": res.best.objective_m,
            "flights": [{"name": f.name, "sha256": f.sha256} for f in fitted],
            "held_out": [{"name": r["flight"], "path_rms_3d_m_before": r["before"]["path_rms_3d_m"],
                          "path_rms_3d_m_after": r["after"]["path_rms_3d_m"]} for r in rows_held],
            "evaluations": len(res.history), "warnings": warnings,
            "uncertainty": {p: list(res.interval(p)) for p in plist},
            "effects_on": sorted(effects), "identified": identified, "estimate_error": estimate_error}
    path = save_model(name, res.model, res.aero, info, force=force, effects=model_eff)
    summary = {"command": "sim calibrate", "name": name, "model_path": str(path),
               "controller": info["controller"], "gains": info["gains"], "window": window,
               "params": list(res.params), "values": res.values,
               "model_sha256": model_sha256(res.model.replace(name=name)),
               "aero": {"ground_effect": res.aero.ground_effect, "drag": res.aero.drag},
               "effects": model_eff.to_dict(), "uncertainty": info["uncertainty"],
               "identified": identified, "estimate_error": estimate_error,
               "fitted": rows_fit, "held_out": rows_held, "evaluations": len(res.history),
               "warnings": warnings, "issues": issues,
               "history": [{"values": e.values, "objective_m": e.objective_m} for e in res.history]}
    return RealDataReport(summary=summary, flights=fitted + held,
                          traces={"before": res.before_traces + [b for b, _ in held_traces],
                                  "after": res.best_traces + [a for _, a in held_traces]})
