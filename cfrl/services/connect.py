"""``cfrl connect`` and ``cfrl scan``: one drone's status, and the drones within reach."""

from __future__ import annotations

import time
from typing import Any

from cfrl.config import FlightLimits
from cfrl.flight import paramio, preflight
from cfrl.flight import params as fparams
from cfrl.flight.connection import DECK_PARAMS, Drone
from cfrl.flight.connection import scan as scan_interfaces
from cfrl.flight.streams import DroneStreams
from cfrl.services.flight_run import flight_limits, open_link, target_uri


def connect_status(uri: str | None = None, limits: FlightLimits | None = None,
                   link_probe_s: float = 0.6) -> dict[str, Any]:
    """One drone's status: protocol version, decks, battery, controller, estimator, link."""
    lim = flight_limits(limits)
    target = target_uri(uri)
    with open_link(target, lim) as drone:
        return drone_status(drone, link_probe_s)


def drone_status(drone: Drone, link_probe_s: float = 0.6) -> dict[str, Any]:
    """:func:`connect_status` of a drone already connected (a fleet's, on its own link)."""
    target = drone.uri
    quality: list[float] = []
    drone.cf.link_statistics.link_quality_updated.add_callback(lambda q: quality.append(float(q)))
    streams = DroneStreams(drone)
    try:
        streams.start()
        # The latency probe pings every 0.1 s from the moment of connection.
        time.sleep(link_probe_s)
        bat = streams.battery_v()
    finally:
        streams.stop()
    cached = lambda name: paramio.cached(drone, name) if paramio.has_param(drone, name) else None  # noqa: E731
    controller = cached(fparams.CONTROLLER_PARAM)
    estimator = cached(fparams.ESTIMATOR_PARAM)
    sup: list[str] = []
    if drone.protocol_version >= 12:
        sup = list(drone.cf.supervisor.read_state_list())
    latency = float(drone.cf.link_statistics.latency.latency)
    return {
        "uri": target, "protocol_version": drone.protocol_version, "connect_s": drone.connect_s,
        "decks": preflight.decks_present(drone),
        "deck_params": {p: cached(p) for p in DECK_PARAMS.values()},
        "battery_v": bat[0] if bat else None, "pm_state": bat[1] if bat else None,
        "controller": fparams.controller_name(controller) if controller is not None else None,
        "estimator": fparams.estimator_name(estimator) if estimator is not None else None,
        "latency_ms": latency if latency > 0 else None,
        "link_quality": quality[-1] if quality else None,
        "supervisor": sup,
        "params": sum(len(v) for v in drone.cf.param.toc.toc.values()),
        "log_variables": sum(len(v) for v in drone.cf.log.toc.toc.values()),
    }


def scan(timeout_s: float = 5.0) -> dict[str, Any]:
    """Reachable drones on every interface (Crazyradio, USB, ``cfrl sim serve`` on UDP)."""
    res = scan_interfaces(timeout_s)
    return {"uris": res.uris, "notes": res.notes}


