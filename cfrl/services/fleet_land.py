"""``cfrl fleet land``: every enabled drone of a fleet file that is flying lands, all at once."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from cfrl.config import FlightLimits
from cfrl.errors import CfrlError
from cfrl.fleet.fleetfile import FleetDrone, load_fleet
from cfrl.flight.connection import connect
from cfrl.flight.session import LANDED_Z_M, FlightSession
from cfrl.flight.streams import DroneStreams
from cfrl.services.fleet import _each
from cfrl.services.fleet_engine import ERRORS, _code, _line
from cfrl.services.flight_run import flight_limits


def fleet_land(fleet_file: str | Path, limits: FlightLimits | None = None) -> dict[str, Any]:
    """Land every enabled drone that is flying, all at once: connect, read its state, then the
    high-level commander's land, wait until down, motors off (:meth:`FlightSession.land`).  A
    drone that cannot be reached is a row with its error; the others still land."""
    fleet = load_fleet(fleet_file)
    lim = flight_limits(limits)

    def land(d: FleetDrone) -> dict[str, Any]:
        drone = connect(d.uri, lim.connect_timeout_s)
        try:
            streams = DroneStreams(drone)
            streams.start()
            try:
                deadline = time.monotonic() + 2.0
                while streams.latest() is None and time.monotonic() < deadline:
                    time.sleep(0.02)
                s = streams.latest()
                flying = bool(drone.cf.supervisor.is_flying) if drone.protocol_version >= 12 else False
                z = float(s.pos[2]) if s is not None else float("nan")
                if not flying and not (math.isfinite(z) and z >= LANDED_Z_M):
                    return {"was_flying": False, "z_before_m": z, "outcome": "on the ground"}
                session = FlightSession(drone, streams, lim)
                # another client may have been streaming setpoints, which outrank the
                # high-level commander's land until released: land() hands over first
                session.airborne = session.streaming = True
                session.land()
                last = streams.latest()
                return {"was_flying": True, "z_before_m": z, "outcome": session.ground_state,
                        "z_after_m": float(last.pos[2]) if last is not None else None}
            finally:
                streams.stop()
        finally:
            drone.close()

    rows = []
    for d, r in zip(fleet.enabled, _each(fleet.enabled, land), strict=True):
        row: dict[str, Any] = {"name": d.name, "uri": d.uri}
        if isinstance(r, BaseException):
            row.update(ok=False, error=_line(r), exit_code=_code(r))
        else:
            row.update(ok=True, **r)
        rows.append(row)
    return {"command": "fleet land", "fleet": fleet.source, "drones": rows,
            "landed": [r["name"] for r in rows if r.get("was_flying")],
            "unreachable": [r["name"] for r in rows if not r["ok"]]}


def raise_if_land_failed(summary: dict[str, Any]) -> None:
    """After the table: the drones that could not be landed, one line (the worst code)."""
    bad = [r for r in summary["drones"] if not r["ok"]]
    if bad:
        code = max(r["exit_code"] for r in bad)
        raise ERRORS.get(code, CfrlError)(
            f"{len(bad)} of {len(summary['drones'])} drones not landed: "
            + "; ".join(f"{r['name']} ({r['error']})" for r in bad))


__all__ = ["fleet_land", "raise_if_land_failed"]
