"""The fleet-flight engine: every enabled drone of a fleet file flies its plan, together.

The plans are :mod:`cfrl.services.fleet_flight`'s (helix, step) and
:mod:`cfrl.services.fleet_hover`'s.  Each drone flies on its own thread through
:func:`~cfrl.services.flight_run.run_flight` (its own link, recorder, preflight, session,
guaranteed landing) with :func:`cfrl.flight.trajectory.fly` (or its plan's own flight).
Before any link opens, the plans are checked against the minimum separation
(:mod:`cfrl.fleet.separation`: where the drones stand and where they fly together; a refusal
is a PreflightError, exit 5, naming the pair).  Three things join the flights:

- a **start line** (:class:`StartLine`): after its climb each drone holds its trajectory's
  start until every drone is there; then all start at one host instant (a shared start time,
  not a broadcast command: the skew between them is measured and reported);
- a **shared abort** (:class:`FleetSignal`): the request every session checks before each
  setpoint and on every wait.  One drone failing (a safety abort, a lost link, a preflight
  refusal, a flight error), Ctrl-C, or the separation guard trips it, and every other drone's
  session raises :class:`FleetAbort` at its next check and lands (``on_abort="continue"``:
  one drone's own failure leaves the others flying; Ctrl-C and the guard still land all);
- a **separation guard** (:class:`SeparationGuard`): a thread reads every drone's latest
  estimate, in the world frame, and trips the abort (:class:`SeparationAbort`, exit 6) when
  two drones, one of them airborne, come closer than ``min_separation`` m.

Frames: the Lighthouse deck measures world positions, so a drone's estimate there is in the
world frame and its trajectory is moved onto its ``initial_position``; the Flow deck is a
relative sensor whose estimate starts at 0, 0 where the drone took off, so its trajectory is
flown unshifted (about its take-off point in the world), and the guard adds the drone's
``initial_position`` to its estimate to compare it with the others.

Logs: one MCAP for the whole fleet flight (:class:`~cfrl.telemetry.fleet_log.FleetLogWriter`),
each drone's channels under its own prefix (``/cf1/pose`` …), its provenance and result as
``cfrl.flight/<drone>`` and ``cfrl.result/<drone>``, the fleet file attached.  ``live`` (a
port) streams that same layout to Foxglove while the fleet flies, with or without a file: one
scene, each drone its own body frame and reference path under its prefix.  SI units: m, s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.config import FlightLimits
from cfrl.control.trajectories import Helix, Hover, Step
from cfrl.errors import (
    CfrlError,
    ConfigError,
    FlightError,
    LinkError,
    LogWriteError,
    PreflightError,
    SafetyAbort,
)
from cfrl.fleet.fleetfile import Fleet, FleetDrone
from cfrl.fleet.separation import closest_planned, conflicts, planned_path
from cfrl.flight.fleet_sync import (
    START_WAIT_S,
    FleetAbort,
    FleetSignal,
    SeparationAbort,
    SeparationGuard,
    StartLine,
)
from cfrl.flight.safety import InterruptGuard, OperatorInterrupt
from cfrl.flight.session import LANDED_Z_M, SETPOINT_MODES
from cfrl.flight.trajectory import fly
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.services.flight_run import FlightContext, check_inside, run_flight, target_uri
from cfrl.services.live_view import open_live
from cfrl.services.verdict import rmse_verdict
from cfrl.telemetry.fleet_log import drone_token

FleetTrajectory = Helix | Step | Hover

FLEET_DECKS = ("flow", "lighthouse")
ON_ABORT = ("land", "continue")


def arm_span_m(model: CF2X = DEFAULT_MODEL) -> float:
    """The airframe's size, m: rotor tip to rotor tip across a diagonal (2·(arm + prop radius);
    0.126 m for the CF2X)."""
    return 2.0 * (model.arm + model.prop_radius)


DEFAULT_MIN_SEPARATION_M = 2.0 * arm_span_m()
"""Twice the CF2X's tip-to-tip span (0.251 m), centre to centre."""


@dataclass
class DronePlan:
    """What one drone flies: its fleet entry, URI, trajectory (m, its estimate's frame), the
    offset (m) from its estimate to the world frame and its log path."""

    drone: FleetDrone
    uri: str
    traj: FleetTrajectory
    to_world: np.ndarray
    log: Path | None


def moved(traj: FleetTrajectory, xy: tuple[float, float]) -> FleetTrajectory:
    """``traj`` moved by ``xy`` (m) in the horizontal plane."""
    if isinstance(traj, Helix):
        return replace(traj, center=(traj.center[0] + xy[0], traj.center[1] + xy[1]))
    if isinstance(traj, Hover):
        return replace(traj, point=(traj.point[0] + xy[0], traj.point[1] + xy[1], traj.point[2]))
    return replace(traj, start=(traj.start[0] + xy[0], traj.start[1] + xy[1], traj.start[2]))


def fleet_plans(fleet: Fleet, traj: FleetTrajectory, deck: str, log: Path | None, lim: FlightLimits,
                what: str, shape: str) -> list[DronePlan]:
    """Each enabled drone's plan (see the module's frames); a trajectory that leaves the
    geofence for one drone is refused naming it (ConfigError, ``shape``: the options that
    made it)."""
    plans = []
    for d in fleet.enabled:
        at = np.array([d.initial_position[0], d.initial_position[1], 0.0])
        if deck == "lighthouse":
            # world-frame estimate: the trajectory is moved to stand on the drone's start
            mine, to_world = moved(traj, (float(at[0]), float(at[1]))), np.zeros(3)
        else:
            # relative estimate from 0, 0 at take-off: the trajectory as it is, the drone's
            # start only needed to compare it with the others
            mine, to_world = traj, at
        # the geofence is enforced on the estimate (SafetyMonitor), so checked in its frame
        path = np.asarray(mine.sample(np.linspace(0, mine.duration, 100))[0])
        try:
            check_inside(path, lim, f"{what} of {d.name}", shape)
        except ConfigError as exc:
            raise ConfigError(f"{exc} (its initial_position {list(d.initial_position)})") from None
        plans.append(DronePlan(d, target_uri(d.uri, deck), mine, to_world, log))
    return plans


@dataclass(frozen=True)
class _InWorld:
    """A drone's trajectory as world positions (its estimate's frame plus its offset), m."""

    plan: DronePlan

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        pos, *rest = self.plan.traj.sample(t)
        return (np.asarray(pos) + self.plan.to_world, *rest)


def check_separation(plans: list[DronePlan], min_m: float, what: str) -> float | None:
    """Refuse (PreflightError, exit 5, one line naming the pair) a fleet whose drones stand,
    or would fly together, closer than ``min_m`` m (0: not checked); returns the least
    planned distance between two drones, m (None for one drone)."""
    paths = [planned_path(p.drone.name, p.drone.initial_position, _InWorld(p), p.traj.duration)
             for p in plans]
    bad = conflicts(paths, min_m, what)
    if bad:
        c = bad[0]
        more = f" (and {len(bad) - 1} more pairs)" if len(bad) > 1 else ""
        raise PreflightError(
            f"{c.a} and {c.b} would be {c.distance_m:.3f} m apart {c.where}{more}, closer than the "
            f"minimum separation of {min_m:.3g} m: no drone flew (move them apart in the fleet "
            "file, or change --min-separation)")
    return closest_planned(paths)


def check_options(deck: str, on_abort: str, min_separation: float | None, setpoints: str,
                  lim: FlightLimits) -> float:
    """The options every fleet flight shares, refused with one line (ConfigError); returns the
    minimum separation, m."""
    if deck not in FLEET_DECKS:
        raise ConfigError(f"deck must be one of {', '.join(FLEET_DECKS)} (a fleet flies on a "
                          f"positioning deck), got {deck!r}")
    if on_abort not in ON_ABORT:
        raise ConfigError(f"--on-abort must be one of {', '.join(ON_ABORT)}, got {on_abort!r}")
    sep = DEFAULT_MIN_SEPARATION_M if min_separation is None else min_separation
    if isinstance(sep, bool) or not isinstance(sep, int | float) or not math.isfinite(sep) or sep < 0:
        raise ConfigError(f"--min-separation must be a finite distance >= 0 m, got {min_separation!r}")
    if setpoints not in SETPOINT_MODES:
        raise ConfigError(f"setpoints must be one of {', '.join(SETPOINT_MODES)}, got {setpoints!r}")
    widest = float(np.linalg.norm(np.subtract(lim.geofence_max, lim.geofence_min)))
    if sep > widest:  # two drones in the box are always closer: the guard would land all at once
        raise ConfigError(f"--min-separation {sep:g} m: wider than the geofence box ({widest:.3g} m "
                          "corner to corner), so every drone would land at once")
    return float(sep)


def check_fleet_log(fleet: Fleet, plans: list[DronePlan], path: Path | None) -> bytes | None:
    """Before any link: the drones' names make distinct topic prefixes and the fleet file (to
    attach) can be read again; its bytes (None without a log)."""
    if path is None:
        return None
    from cfrl.telemetry.fleet_log import drone_tokens

    drone_tokens(p.drone.name for p in plans)  # two names, one prefix: refused before any link
    try:
        return Path(fleet.source).read_bytes()
    except OSError as exc:
        raise ConfigError(f"fleet file {fleet.source}: cannot be read ({exc.strerror})") from None

def _code(exc: BaseException) -> int:
    if isinstance(exc, CfrlError):
        return exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        return SafetyAbort.exit_code
    return 1


def _line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


ERRORS: dict[int, type[CfrlError]] = {2: ConfigError, 4: LinkError, 5: PreflightError, 6: SafetyAbort,
                                      7: FlightError}


@dataclass(frozen=True)
class FleetSpec:
    """What a fleet flight flies and how a drone's flight is judged (the plans' part)."""

    command: str
    """``fleet fly helix`` …: named in the log and in the failure line."""
    trajectory: str
    """The log's ``trajectory``: ``helix``, ``step``."""
    label: str
    """What each session calls the trajectory in its events."""
    judge: Callable[[FlightContext, Any, DronePlan], dict[str, Any]]
    """A drone's result from its flight (on its own clock); it holds ``rmse_m`` and
    ``max_error_m`` at least."""
    row: Callable[[DronePlan], dict[str, Any]]
    """The plan's own fields of a drone's row (where its trajectory is)."""
    result_keys: tuple[str, ...]
    """The judged result's fields copied into a passed drone's row, besides the shared ones."""
    fly: Callable[[FlightContext, DronePlan, StartLine, str], Any] | None = None
    """How a drone flies its plan, given the start line and its name; its flight has ``t0_host``
    (default: :func:`cfrl.flight.trajectory.fly` of its trajectory, held at the line)."""
    verdict: Callable[[dict[str, Any]], dict[str, Any] | None] | None = None
    """A drone's verdict from its result (default: its RMSE against ``max_rmse``)."""


@dataclass
class FleetRun:
    """One fleet flight's inputs, checked (see :func:`fly_fleet`)."""

    spec: FleetSpec
    fleet: Fleet
    plans: list[DronePlan]
    line: str
    deck: str
    gains: Any
    """What run_flight pushes first: a gain set's name or file, a policy's set, or None."""
    log: Path | None
    fleet_bytes: bytes | None
    min_separation: float
    on_abort: str
    setpoints: str
    rate_hz: float
    limits: FlightLimits
    max_rmse: float | None
    planned_closest_m: float | None = None
    flight_kw: dict[str, Any] = field(default_factory=dict)
    """More of :func:`~cfrl.services.flight_run.run_flight`'s arguments (a policy's provenance)."""
    live: int | None = None
    """A port for the Foxglove live view of the whole fleet (None: no live view)."""


def fly_fleet(run: FleetRun, progress: Callable[[str, float | None], None] | None = None
              ) -> dict[str, Any]:
    """Fly every plan of ``run`` together (see the module); the summary of
    :func:`fleet_summary`, with ``log_error`` (the fleet log's write failure, if any)."""
    spec, plans, deck, setpoints, lim = run.spec, run.plans, run.deck, run.setpoints, run.limits
    signal = FleetSignal()
    by_name = {p.drone.name: p for p in plans}
    guard = SeparationGuard(by_name, signal, run.min_separation)
    line_up = StartLine(list(by_name))
    flights: dict[str, Any] = {}
    say = progress or (lambda text, frac: None)
    writer: Any = None
    # before any link: a port that is taken is refused before anything flies
    view = open_live(run.live)
    live_url = view.url if view is not None else None  # the server's port reads 0 once stopped
    if run.log is not None or view is not None:
        from cfrl.telemetry.fleet_log import FleetLogWriter

        src = "sim" if all(p.uri.startswith("sim://") for p in plans) else "mixed" if any(
            p.uri.startswith("sim://") for p in plans) else plans[0].uri.split(":", 1)[0]
        try:
            writer = FleetLogWriter(run.log, {"command": run.line, "fleet": run.fleet.source, "deck": deck,
                                              "trajectory": spec.trajectory, "source": src,
                                              "setpoints": setpoints},
                                    {Path(run.fleet.source).name: run.fleet_bytes or b""},
                                    drones=[p.drone.name for p in plans], live=view)
        except BaseException:
            if view is not None:
                view.close()
            raise

    def one(plan: DronePlan) -> dict[str, Any]:
        name = plan.drone.name

        def body(ctx: FlightContext) -> dict[str, Any]:
            guard.register(name, ctx)
            try:
                # the fleet may have aborted while this drone was in preflight: no take-off
                ctx.session.check(True)
                if spec.fly is not None:
                    flight = spec.fly(ctx, plan, line_up, name)
                else:
                    flight = fly(ctx.session, plan.traj, plan.traj.duration, spec.label,
                                 ready=lambda s, start: line_up.hold(name, s, start, START_WAIT_S))
            except BaseException as exc:
                own_failure(name, exc)  # the others land now, while this one lands itself
                raise
            flights[name] = flight
            return {**spec.judge(ctx, flight, plan), "t0_host": flight.t0_host}

        rec = None if writer is None else (lambda meta, att: writer.drone(name, meta, att))
        try:
            return run_flight(command=spec.command, command_line=run.line, uri=plan.uri, deck=deck,
                              gains=run.gains, log=None, limits=lim, progress=None,
                              setpoints=setpoints, rate_hz=run.rate_hz, body=body,
                              trajectory=spec.trajectory, interrupt=signal, recorder=rec,
                              **run.flight_kw)
        except BaseException as exc:
            own_failure(name, exc)  # before the take-off (link, preflight): nothing to land
            raise

    def own_failure(name: str, exc: BaseException) -> None:
        line_up.withdraw(name)  # (--on-abort continue) the others do not wait for it
        if isinstance(exc, FleetAbort | KeyboardInterrupt) and signal.requested.is_set():
            return  # this drone is landing because of the fleet's abort, not failing of its own
        if run.on_abort == "land":
            signal.trip(f"{name} failed: {_line(exc)}", by=name)

    say(f"flying {len(plans)} drones", None)
    results: list[Any] = []
    guard.start()
    try:
        with InterruptGuard() as ctrl_c, ThreadPoolExecutor(max_workers=len(plans),
                                                            thread_name_prefix="cfrl-fleet") as pool:
            futures = [pool.submit(one, p) for p in plans]
            try:
                while not all(f.done() for f in futures):
                    if ctrl_c.requested.is_set():
                        signal.trip(f"interrupted by the operator ({ctrl_c.signal_name or 'SIGINT'})")
                    time.sleep(0.05)
            except KeyboardInterrupt:
                # a second Ctrl-C: every session stops its motors at its next check; those
                # already landing are told to stop at once, from here
                signal.trip("interrupted by the operator (a second interrupt)")
                signal.hard = True
                for ctx in list(guard.contexts.values()):
                    try:
                        ctx.session.cf.high_level_commander.stop()
                        ctx.session.cf.commander.send_stop_setpoint()
                    except Exception:  # noqa: BLE001, S110 - a dead link: its watchdog stops it
                        pass
                for f in futures:
                    f.exception()
            for f in futures:
                exc = f.exception()
                results.append(exc if exc is not None else f.result())
    finally:
        guard.stop()
        log_error = _close_log(writer)
        if view is not None:
            view.close()
    out = fleet_summary(run, results, guard, signal, flights)
    out["log_error"] = log_error
    out["live"] = live_url
    return out


def _close_log(writer: Any) -> str | None:
    """Close the fleet log once every drone has landed; a write failure is kept, not raised
    (the drones have flown and their results are measured)."""
    if writer is None:
        return None
    try:
        writer.close()
    except LogWriteError as exc:
        return str(exc)
    return None


SHARED_KEYS = ("rmse_m", "max_error_m", "clock", "gains", "battery_v")


def fleet_summary(run: FleetRun, results: list[Any], guard: SeparationGuard, signal: FleetSignal,
                  flights: dict[str, Any]) -> dict[str, Any]:
    """A row per drone (its verdict against ``max_rmse``, its start's offset from the first
    drone's, its outcome) and, when any drone failed, ``failure`` (``exit_code`` and one
    ``message``), which :func:`raise_if_fleet_failed` raises."""
    command, fleet = run.spec.command, run.fleet
    rows: list[dict[str, Any]] = []
    t0s = {n: f.t0_host for n, f in flights.items()}
    first = min(t0s.values()) if t0s else None
    own: list[tuple[str, int, str]] = []  # (drone, exit code, why) of failures of their own
    for plan, r in zip(run.plans, results, strict=True):
        name = plan.drone.name
        ctx = guard.contexts.get(name)
        last = ctx.streams.latest() if ctx is not None else None
        row: dict[str, Any] = {"name": name, "uri": plan.uri,
                               "initial_position": list(plan.drone.initial_position),
                               **run.spec.row(plan),
                               "log": str(plan.log) if plan.log else None,
                               "log_drone": drone_token(name) if plan.log else None,
                               "final_z_m": float(last.pos[2]) if last is not None else None,
                               "on_floor": None if last is None else bool(last.pos[2] < LANDED_Z_M)}
        if isinstance(r, BaseException):
            landed_by_fleet = isinstance(r, FleetAbort | KeyboardInterrupt) and signal.requested.is_set() \
                and signal.by != name
            row.update(ok=False, exit_code=_code(r), error=_line(r), aborted_by_fleet=landed_by_fleet)
            if not landed_by_fleet:
                own.append((name, _code(r), _line(r)))
        else:
            verdict = run.spec.verdict(r) if run.spec.verdict else rmse_verdict(r["rmse_m"], run.max_rmse)
            row.update(ok=verdict is None or verdict["passed"], exit_code=0, verdict=verdict,
                       **{k: r.get(k) for k in SHARED_KEYS}, sim_realtime=r.get("sim_realtime"),
                       log_error=r.get("log_error"), aborted_by_fleet=False,
                       **{k: r.get(k) for k in run.spec.result_keys})
            if name in t0s and first is not None:
                row["start_offset_s"] = t0s[name] - first
            if not row["ok"]:
                row["exit_code"] = FlightError.exit_code
                row["error"] = verdict["reason"] if verdict else ""
                own.append((name, FlightError.exit_code, row["error"]))
        rows.append(row)
    skew = (max(t0s.values()) - min(t0s.values())) if len(t0s) > 1 else (0.0 if t0s else None)
    summary: dict[str, Any] = {
        "command": command, "fleet": fleet.source, "form": fleet.form, "deck": run.deck,
        "drones": rows, "start_skew_s": skew, "min_separation_m": run.min_separation,
        "planned_closest_m": run.planned_closest_m, "on_abort": run.on_abort,
        "closest_m": guard.closest_m if math.isfinite(guard.closest_m) else None,
        "closest_pair": list(guard.closest_pair) if math.isfinite(guard.closest_m) else None,
        "log": str(run.log) if run.log else None,
        "disabled": [d.name for d in fleet.drones if not d.enabled],
        "abort": signal.reason or None, "failure": None}
    failed = [r["name"] for r in rows if not r["ok"]]
    if failed:
        landed = [r["name"] for r in rows if r.get("aborted_by_fleet")]
        if signal.requested.is_set() and signal.by is None:
            code = SafetyAbort.exit_code  # the guard or Ctrl-C stopped the fleet
            message = (f"{command} aborted: {signal.reason}; stopped with the fleet: "
                       f"{', '.join(landed) or 'none'}")
            mine = [(n, why) for n, _, why in own]
            if mine:
                message += "; failed on their own: " + "; ".join(f"{n}: {why}" for n, why in mine)
        else:
            code = max(c for _, c, _ in own) if own else SafetyAbort.exit_code
            names = [n for n, _, _ in own]
            message = (f"{command} failed on {', '.join(names) or ', '.join(failed)}: "
                       + ("; ".join(f"{n}: {why}" for n, _, why in own) or signal.reason))
            if landed:
                message += f"; stopped with the fleet: {', '.join(landed)}"
        summary["failure"] = {"exit_code": code, "message": message,
                              "separation": signal.kind is SeparationAbort and signal.requested.is_set()}
    return summary


def raise_if_fleet_failed(summary: dict[str, Any]) -> None:
    """The fleet flight's failure as its exception (one line; exit code the worst drone's)."""
    f = summary.get("failure")
    if not f:
        return
    if f.get("separation"):
        raise SeparationAbort(f["message"])
    if summary.get("abort", "") and str(summary["abort"]).startswith("interrupted by the operator"):
        raise OperatorInterrupt(f["message"])
    raise ERRORS.get(f["exit_code"], CfrlError)(f["message"])


__all__ = ["DEFAULT_MIN_SEPARATION_M", "DronePlan", "FleetRun", "FleetSpec", "SeparationGuard",
           "arm_span_m", "check_fleet_log", "check_options", "check_separation", "fleet_plans",
           "fly_fleet", "moved", "raise_if_fleet_failed"]
