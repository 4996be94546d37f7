"""What every drone job shares: the URI, the link, the gain set, and one flight from
connect to landed (:func:`run_flight`).

The URI is resolved ``--uri`` > ``CFRL_URI`` > config file > ``sim://`` and a ``sim://``
query is validated before any driver loads (a bad option is bad input, exit 2, at once);
links open with a timeout.  Flights record to MCAP through
:class:`cfrl.telemetry.FlightRecorder` when asked, and their summaries use the ``cfrl sim``
keys (``rmse_m``, ``max_error_m``, ``rise_time_s`` …) plus ``log``.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.config import FlightLimits, load_config, resolve_uri
from cfrl.control.gains import MellingerGains
from cfrl.errors import ConfigError, GainError, LogFileError
from cfrl.flight import paramio, preflight
from cfrl.flight import params as fparams
from cfrl.flight.connection import DECKS, Drone, connect, uri_for_deck
from cfrl.flight.policy_loop import PolicyFlight
from cfrl.flight.safety import InterruptGuard
from cfrl.flight.session import SETPOINT_MODES, FlightSession, Progress
from cfrl.flight.shaping import PositionLoopGains, SetpointShaper
from cfrl.flight.streams import DroneStreams
from cfrl.flight.trajectory import TrajectoryFlight
from cfrl.services.live_view import closing_live, open_live, read_log_configs
from cfrl.services.outputs import check_output

FLIGHT_LOG_DIR = Path("flight_logs")



@dataclass(frozen=True)
class LogTo:
    """A log to ``path`` (``None``: the default path) that may replace an existing file
    (``--overwrite``); any other log spec refuses a file that exists."""

    path: Path | None = None
    overwrite: bool = False


LogSpec = bool | str | Path | LogTo | None
"""``None``/``False``: no log; ``True``: ``flight_logs/<UTC time>-<command>.mcap``; a path;
:class:`LogTo`.  An existing file is refused unless the spec is a ``LogTo(overwrite=True)``."""


def flight_limits(limits: FlightLimits | None) -> FlightLimits:
    return limits or load_config().flight


def target_uri(uri: str | None, deck: str | None = None) -> str:
    """The URI to open; a ``sim://`` query is checked here, before any driver loads, so a bad
    option (``deck=banana``, ``loss=2``) is bad input (exit 2) at once."""
    target = uri_for_deck(resolve_uri(uri), deck)
    if target.startswith("sim://"):
        from cfrl.firmware.options import parse_uri

        parse_uri(target)
    return target


@contextmanager
def open_link(uri: str, limits: FlightLimits) -> Iterator[Drone]:
    drone = connect(uri, limits.connect_timeout_s)
    try:
        yield drone
    finally:
        drone.close()


def gains_ref(spec: str | MellingerGains | None) -> Any:
    """A :class:`cfrl.rl.common.registry.GainsRef`: a version verified (files, id, values) first."""
    from cfrl.rl.common.registry import GainsRef, resolve_gains_ref

    if isinstance(spec, MellingerGains):
        return GainsRef("custom", spec, spec.sha256(), None)
    return resolve_gains_ref(spec)


def gain_set(spec: str | MellingerGains | None) -> tuple[str, MellingerGains, str]:
    r = gains_ref(spec)
    return r.ident, r.gains, r.sha256


def default_log_path(command: str, now: datetime | None = None) -> Path:
    """``flight_logs/<UTC time>-<command>.mcap`` (command with spaces as dashes)."""
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%dT%H%M%SZ")
    return FLIGHT_LOG_DIR / f"{stamp}-{command.replace(' ', '-')}.mcap"


def log_path_for(log: LogSpec, command: str) -> Path | None:
    if log is None or log is False:
        return None
    if isinstance(log, LogTo):
        return log.path if log.path is not None else default_log_path(command)
    if log is True:
        return default_log_path(command)
    return Path(log)


def check_log(log: LogSpec, command: str) -> Path | None:
    """The log's path, checked before connecting: writable, and not an earlier log unless
    the spec says to overwrite it."""
    overwrite = isinstance(log, LogTo) and log.overwrite
    return check_output(log_path_for(log, command), "flight log", overwrite=overwrite)


def param_snapshot(drone: Drone) -> dict[str, float | int | str]:
    out: dict[str, float | int | str] = {}
    for group, names in drone.cf.param.values.items():
        for name, text in names.items():
            full = f"{group}.{name}"
            try:
                out[full] = paramio.cached(drone, full)
            except Exception:  # noqa: BLE001 - a value cflib could not type stays text
                out[full] = str(text)
    return out


def command_line(words: list[str], options: dict[str, Any]) -> str:
    parts = ["cfrl", *words]
    for key, value in options.items():
        if value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            parts.append(flag)
        elif isinstance(value, list | tuple):
            parts += [flag, *(f"{v:g}" if isinstance(v, float) else str(v) for v in value)]
        else:
            parts += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    return shlex.join(parts)


@dataclass
class FlightContext:
    """What a flight job holds while it flies (passed to its body)."""

    drone: Drone
    streams: DroneStreams
    session: FlightSession
    recorder: Any
    preflight: preflight.PreflightReport
    gains_id: str | None
    gains_sha256: str | None


@dataclass
class FlightResult:
    """A flight's ``--json`` summary and, for plots, what was measured."""

    summary: dict[str, Any]
    flight: TrajectoryFlight | PolicyFlight | None = None


def flown_gains(drone: Drone, gset: MellingerGains | None, gid: str | None, gsha: str | None
                 ) -> tuple[dict[str, float], str, str]:
    """The gains a flight flies, with their id and sha256: the set to push, or (none given) the
    drone's own, read back so the log says what flew."""
    if gset is not None:
        return gset.to_params(), gid or "custom", gsha or gset.sha256()
    current = fparams.read_values(drone, fparams.gain_param_names())
    known = known_set(drone, current)
    if known is not None:
        return current, f"current (= {known[0]})", known[1]
    own = MellingerGains(**{k.split(".", 1)[1]: v for k, v in current.items()})
    return current, "current", own.sha256()


def known_set(drone: Drone, current: dict[str, float]) -> tuple[str, str] | None:
    """(id, sha256) of the named set or gains version the drone holds, if it holds one: the
    firmware stores float32, so a set is recognised at that precision."""
    from cfrl.control.gains import NAMED_SETS
    from cfrl.errors import ArtifactError
    from cfrl.rl.common.registry import list_versions, resolve_gains

    candidates: list[tuple[str, MellingerGains, str]] = [
        (name, g, g.sha256()) for name, g in NAMED_SETS.items() if name != "default"]
    try:
        names = list_versions("gains")
    except ArtifactError:
        names = []  # no usable policies folder: the named sets only
    for v in names:
        try:
            candidates.append(resolve_gains(v))
        except (ArtifactError, GainError):
            continue  # a broken version is not a match; `params push` would say why
    for ident, g, sha in candidates:
        if all(paramio.as_firmware(drone, n, x) == current[n] for n, x in g.to_params().items()):
            return ident, sha
    return None


def run_flight(*, command: str, command_line: str, uri: str | None, deck: str,
               gains: str | MellingerGains | None, log: LogSpec, limits: FlightLimits | None,
               progress: Progress | None, setpoints: str, rate_hz: float,
               body: Callable[[FlightContext], dict[str, Any]], trajectory: str,
               policy: tuple[str, str, str] | None = None,
               extra_attachments: dict[str, bytes] | None = None,
               outputs: Sequence[tuple[Path | None, str]] = (), live: int | None = None,
               log_configs: list[Path] | None = None,
               interrupt: InterruptGuard | None = None,
               recorder: Callable[[dict[str, str], dict[str, bytes]], Any] | None = None
               ) -> dict[str, Any]:
    """Connect, record, preflight, fly ``body`` in a session, land; the summary dict.

    Everything that can be refused is refused before the link opens: the deck and setpoint
    mode, the gain set (verified), the URI's options, the log path and every other path in
    ``outputs`` (``(path, what)``, e.g. a plot written after landing).  A log that fails
    once the flight has flown (a full disk) does not lose the flight: the summary comes
    back with ``log_error`` saying what happened, for the caller to print and report.
    ``live``: a port for the Foxglove live view (:mod:`cfrl.services.live_view`);
    ``log_configs``: cfclient log-configuration files whose blocks are logged too.
    ``interrupt``: a request shared with other flights (a fleet's abort) that the session
    checks at every setpoint instead of its own Ctrl-C guard (used as is, not entered).
    ``recorder``: makes the flight's recorder from its metadata and attachments instead of a
    file at ``log`` (a fleet flight's drone in the shared log,
    :meth:`cfrl.telemetry.fleet_log.FleetLogWriter.drone`)."""
    if deck not in DECKS:
        raise ConfigError(f"deck must be one of {', '.join(DECKS)}, got {deck!r}")
    if setpoints not in SETPOINT_MODES:
        raise ConfigError(f"setpoints must be one of {', '.join(SETPOINT_MODES)}, got {setpoints!r}")
    lim = flight_limits(limits)
    target = target_uri(uri, deck)
    # Resolve and validate the gain set before connecting: a bad set never reaches a drone.
    gref = gains_ref(gains) if gains is not None else None
    gid, gset, gsha = (gref.ident, gref.gains, gref.sha256) if gref else (None, None, None)
    path = check_log(log, command)
    for out_path, what in outputs:
        check_output(out_path, what)
    say = progress or (lambda text, frac: None)
    summary: dict[str, Any] = {"command": command, "uri": target, "deck": deck,
                               "gains": gid, "gains_sha256": gsha,
                               "gains_version_id": gref.version_id if gref else None, "setpoints": setpoints,
                               "log": str(path) if path else None}
    extra_blocks = read_log_configs(log_configs)  # refused before connecting, like a bad gain set
    extra_attachments = {**(extra_attachments or {}), **extra_blocks.attachments}
    summary["log_configs"] = [b.name for b in extra_blocks.specs]
    view = open_live(live)  # before connecting: a taken port is refused before anything flies
    summary["live"] = view.url if view is not None else None
    flown = False
    guard_cm: Any = nullcontext(interrupt) if interrupt is not None else InterruptGuard()
    with closing_live(view), guard_cm as guard:
        say(f"connecting to {target}", None)
        with open_link(target, lim) as drone:
            values, summary["gains"], summary["gains_sha256"] = flown_gains(drone, gset, gid, gsha)
            meta = {"command": command_line, "uri": target, "deck": deck, "trajectory": trajectory,
                    "gains_id": summary["gains"], "gains_sha256": summary["gains_sha256"],
                    "gains_version_id": (gref.version_id or "") if gref else "",
                    "policy_id": policy[0] if policy else "", "policy_sha256": policy[1] if policy else "",
                    "policy_version_id": policy[2] if policy else "",
                    "source": "sim" if target.startswith("sim://") else target.split(":", 1)[0],
                    "setpoints": setpoints}
            attachments = {"gains.json": json.dumps(values, indent=2).encode(), **(extra_attachments or {})}
            if recorder is not None:
                rec_cm = recorder(meta, attachments)
            elif path is not None or view is not None:
                from cfrl.telemetry import FlightRecorder

                rec_cm: Any = FlightRecorder(path, meta, attachments, live=view)
            else:
                rec_cm = nullcontext(None)
            try:
                with rec_cm as rec:
                    streams = DroneStreams(drone, rec)
                    try:
                        streams.start()
                        for spec in extra_blocks.specs:
                            streams.add_logged_block(spec.name, spec.names, spec.period_ms)
                        if rec is not None:
                            rec.event("connected", f"{target} in {drone.connect_s:.1f} s")
                        say("preflight", None)

                        def select(report: preflight.PreflightReport) -> None:
                            if gset is None:
                                preflight.select_controller(drone, report)
                                return
                            fparams.push(drone, gset, gid or "custom")
                            report.controller = "Mellinger"
                            report.checks.append(f"gains {gid} pushed and verified, Mellinger selected")

                        pre = preflight.run_preflight(drone, streams, lim, deck, select=select)
                        if rec is not None:
                            rec.params(param_snapshot(drone))
                            rec.event("preflight", "; ".join(pre.checks))
                        shaper = None
                        if setpoints == "shaped":
                            pulled = fparams.read_values(drone, fparams.gain_param_names())
                            shaper = SetpointShaper(PositionLoopGains.from_params(pulled), 1.0 / rate_hz)
                        session = FlightSession(drone, streams, lim, recorder=rec, interrupt=guard,
                                                progress=progress, rate_hz=rate_hz, setpoints=setpoints,
                                                shaper=shaper)
                        with session:
                            session.arm()
                            ctx = FlightContext(drone, streams, session, rec, pre, gid, gsha)
                            results = body(ctx)
                        summary.update(results)
                        summary["battery_v"] = pre.battery_v
                        summary["preflight"] = pre.checks
                        summary["recording_errors"] = streams.record_errors
                        note_sim_lateness(drone, summary, rec)
                        flown = True
                        if rec is not None:
                            rec.add_metadata("cfrl.result", flat_summary(summary))
                    finally:
                        streams.stop()
            except LogFileError as exc:
                if not flown:
                    raise
                # The drone has landed and the results are measured: keep them.
                summary["log_error"] = str(exc)
    return summary


def note_sim_lateness(drone: Drone, summary: dict[str, Any], rec: Any) -> None:
    """On ``sim://``: the simulated drone's late/skipped ms into the summary, and a
    ``foxglove.Log`` warning in the flight log when its clock fell behind (a busy host)."""
    from cfrl.link import sim_lateness

    rt = sim_lateness(drone.cf)
    summary["sim_realtime"] = rt
    if rt is not None and rec is not None and (rt["late_ms"] or rt["skipped_ms"] or rt["errors"]):
        rec.message("warning", f"simulated drone fell behind real time: {rt['late_ms']} ms late "
                               f"(at most {rt['late_ms_max']} ms), {rt['skipped_ms']} ms skipped, "
                               f"{rt['errors']} firmware errors")


def flat_summary(summary: dict[str, Any]) -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            for kk, vv in v.items():
                out[f"{k}.{kk}"] = f"{vv:.6g}" if isinstance(vv, float) else str(vv)
        elif isinstance(v, float):
            out[k] = f"{v:.6g}"
        elif v is not None and not isinstance(v, list):
            out[k] = str(v)
    return out




def check_inside(points: np.ndarray, lim: FlightLimits, what: str, given: str = "") -> None:
    """ConfigError unless every point of the ``what`` is finite and inside the geofence box;
    ``given`` (the options that shaped it, "--radius 2 m, …") is named in the error."""
    lo, hi = np.asarray(lim.geofence_min), np.asarray(lim.geofence_max)
    said = f" ({given})" if given else ""
    # NaN compares false with every bound: a path of NaN would pass the box test below
    if not np.all(np.isfinite(points)):
        raise ConfigError(f"the {what} is not finite everywhere{said}")
    if np.any(points < lo) or np.any(points > hi):
        box = " .. ".join("(" + ", ".join(f"{v:g}" for v in c) + ")" for c in (lo, hi))
        raise ConfigError(f"the {what} leaves the geofence box {box} m{said}")


