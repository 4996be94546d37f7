"""``cfrl fleet status`` and ``cfrl fleet params push``: every enabled drone of a fleet file.

Each drone gets its own link (cfrl's :func:`~cfrl.flight.connection.connect`, which waits for
every parameter value) on its own thread, as cflib's ``Swarm`` runs one link per drone in
parallel.  A push is all or none: the set is resolved and validated once, every drone is
connected before anything is written, each drone's push verifies by reading back; if any
drone fails, every drone that took the set gets its previous values back (and the failing
one restores itself, :func:`cfrl.flight.params.push`).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from cfrl.config import FlightLimits
from cfrl.control.gains import NAMED_SETS, MellingerGains, validate
from cfrl.errors import CfrlError, FlightError, LinkError
from cfrl.fleet.fleetfile import Fleet, FleetDrone, load_fleet
from cfrl.flight import paramio
from cfrl.flight import params as fparams
from cfrl.flight.connection import Drone, connect
from cfrl.services.connect import drone_status
from cfrl.services.flight_run import flight_limits, gains_ref

T = TypeVar("T")
SELFTEST = "system.selftestPassed"


def _each(drones: tuple[FleetDrone, ...], work: Callable[[FleetDrone], T]) -> list[T | BaseException]:
    """``work`` on every drone at once (one thread each); its result or its exception."""
    def guarded(d: FleetDrone) -> T | BaseException:
        try:
            return work(d)
        except Exception as exc:  # noqa: BLE001 - reported per drone
            return exc

    with ThreadPoolExecutor(max_workers=len(drones), thread_name_prefix="cfrl-fleet") as pool:
        return list(pool.map(guarded, drones))


def _why(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def onboard_gain_set(values: dict[str, float], root: Path | None = None) -> str:
    """The gain set a drone holds: the named set (``firmware``, ...) or gains version
    (``gains/vN``) whose every ``ctrlMel`` value is the drone's as a float32 (what the firmware
    stores), else ``unknown``."""
    from cfrl.rl.common.registry import list_versions, load_version_gains, resolve

    onboard = {k: float(v) for k, v in values.items() if k.startswith("ctrlMel.")}

    def held(g: MellingerGains) -> bool:
        want = g.to_params()
        return set(want) <= set(onboard) and all(float(np.float32(v)) == float(np.float32(onboard[k]))
                                                 for k, v in want.items())

    for name, g in NAMED_SETS.items():
        if held(g):
            return name
    for name in reversed(list_versions("gains", root)):
        try:
            if held(load_version_gains(resolve("gains", name, root))):
                return f"gains/{name}"
        except CfrlError:
            continue
    return "unknown"


def fleet_status(fleet_file: str | Path, limits: FlightLimits | None = None,
                 link_probe_s: float = 0.6) -> dict[str, Any]:
    """Every enabled drone's status (``cfrl connect``'s, plus the gain set on board), side by
    side; a drone that cannot be reached is a row with its error."""
    fleet = load_fleet(fleet_file)
    lim = flight_limits(limits)

    def status(d: FleetDrone) -> dict[str, Any]:
        drone = connect(d.uri, lim.connect_timeout_s)
        try:
            s = drone_status(drone, link_probe_s)
            s["gains"] = onboard_gain_set(fparams.pull(drone))
            st = paramio.cached(drone, SELFTEST) if paramio.has_param(drone, SELFTEST) else None
            s["selftest_passed"] = None if st is None else bool(st)
            return s
        finally:
            drone.close()

    rows = []
    for d, r in zip(fleet.enabled, _each(fleet.enabled, status), strict=True):
        row: dict[str, Any] = {"name": d.name, "uri": d.uri, "initial_position": list(d.initial_position)}
        if isinstance(r, BaseException):
            row.update(ok=False, error=_why(r))
        else:
            row.update(ok=True, **r)
        rows.append(row)
    return {"command": "fleet status", "fleet": fleet.source, "form": fleet.form,
            "drones": rows, "reachable": sum(r["ok"] for r in rows),
            "disabled": [d.name for d in fleet.drones if not d.enabled]}


def fleet_push(gainset: str, fleet_file: str | Path, limits: FlightLimits | None = None
               ) -> dict[str, Any]:
    """Push one gain set to every enabled drone, all or none (see the module notes)."""
    ref = gains_ref(gainset)  # resolved (files, id) and bounds-checked once, before any link
    validate(ref.gains)
    fleet: Fleet = load_fleet(fleet_file)
    lim = flight_limits(limits)
    drones = fleet.enabled
    with ExitStack() as stack:
        links = _each(drones, lambda d: connect(d.uri, lim.connect_timeout_s))
        for link in links:
            if isinstance(link, Drone):
                stack.callback(link.close)
        down = [(d, r) for d, r in zip(drones, links, strict=True) if isinstance(r, BaseException)]
        if down:
            raise LinkError("fleet push: nothing written; cannot reach "
                            + "; ".join(f"{d.name} ({_why(r)})" for d, r in down))
        by_name = dict(zip((d.name for d in drones), links, strict=True))
        reports = _each(drones, lambda d: fparams.push(by_name[d.name], ref.gains, ref.ident,  # type: ignore[arg-type]
                                                       extra=ref.extra_params))
        failed = [(d, r) for d, r in zip(drones, reports, strict=True) if isinstance(r, BaseException)]
        if failed:
            done = [(d, r) for d, r in zip(drones, reports, strict=True) if isinstance(r, fparams.PushReport)]
            pushed = dict(done)
            undone = _each(tuple(pushed), lambda d: fparams.undo(by_name[d.name], pushed[d]))  # type: ignore[arg-type]
            stuck = [f"{d.name} ({', '.join(u) if isinstance(u, list) else _why(u)})"
                     for (d, _), u in zip(done, undone, strict=True) if not isinstance(u, list) or u]
            what = "; ".join(f"{d.name}: {_why(r)}" for d, r in failed)
            tail = (f"restored {', '.join(d.name for d, _ in done)} to their previous gains" if done else
                    "no other drone had taken it")
            if stuck:
                tail += f"; could NOT restore {', '.join(stuck)}"
            raise FlightError(f"fleet push of {ref.ident} failed on {what}; {tail}")
    return {"command": "fleet params push", "fleet": fleet.source, "gains": ref.ident,
            "gains_sha256": ref.sha256,
            "drones": [{"name": d.name, **r.to_dict()} for d, r in zip(drones, reports, strict=True)
                       if isinstance(r, fparams.PushReport)]}


__all__ = ["fleet_push", "fleet_status", "onboard_gain_set"]
