"""``cfrl sim serve``: simulated Crazyflies behind UDP, for any cflib program (one, or a fleet
of N on consecutive ports in one shared world, :mod:`cfrl.link.fleet_server`)."""

from __future__ import annotations

import math
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError
from cfrl.services.inputs import MAX_WAIT_S


def serve_sim(*, host: str, port: int, duration_s: float | None, stop: threading.Event,
              on_ready: Callable[[Any], None] | None = None, drones: int = 1,
              spacing: float = 1.0, fleet_file: Path | None = None, clock: str = "threads",
              processes: int = 1, **options: Any) -> dict[str, Any]:
    """Validate the simulated drone's ``options`` (the fields of
    :class:`cfrl.firmware.options.SimOptions`), serve it at ``udp://host:port`` until
    ``stop`` is set or ``duration_s`` has passed; the server's summary.

    ``drones`` > 1 serves a fleet (:class:`cfrl.link.fleet_server.FleetServer`: ports ``port``
    to ``port + drones - 1``, on a grid ``spacing`` m apart, each its own EEPROM file, their
    ticks on one shared thread or, ``clock="threads"``, a thread each; ``processes`` > 1:
    split over that many worker processes, :class:`cfrl.link.fleet_processes.ProcessFleet`) and the
    summary has a row per drone and the world's closest approach.  ``fleet_file``: where to
    write crazyswarm2's ``crazyflies.yaml`` listing the served drones (checked before anything
    is served, written once every port is bound, before ``on_ready``)."""
    from cfrl.firmware.options import SimOptions
    from cfrl.link.fleet_processes import ProcessFleet
    from cfrl.link.fleet_server import FleetServer, check_fleet, drone_options
    from cfrl.link.udp_server import SimServer, serve_until
    from cfrl.services.outputs import check_output

    check_address(host, port)
    if duration_s is not None and not (math.isfinite(duration_s) and 0 < duration_s <= MAX_WAIT_S):
        raise ConfigError(f"--duration {duration_s:g}: give a positive number of seconds, at most "
                          f"{MAX_WAIT_S:.3g} (or leave it out to serve until Ctrl-C)")
    check_fleet(drones, port, spacing, clock, processes)
    opts = SimOptions(**options)
    for i in range(drones):
        drone_options(opts, i, drones, spacing).check_files()
    check_output(fleet_file, "--fleet-file")
    server: Any
    if drones == 1:
        server = SimServer(opts, host, port)
    elif processes == 1:
        server = FleetServer(opts, drones, host, port, spacing, clock)
    else:
        server = ProcessFleet(opts, drones, processes, host, port, spacing, clock)

    def ready(served: Any) -> None:
        if fleet_file is not None:
            write_fleet_file(served, fleet_file)
        if on_ready is not None:
            on_ready(served)

    return serve_until(server, duration_s, stop, ready)


def write_fleet_file(served: Any, path: Path) -> Path:
    """crazyswarm2's ``crazyflies.yaml`` for a started :class:`SimServer` (one drone, ``cf1``)
    or :class:`FleetServer` (``cf1``…), each at its start on the floor."""
    from cfrl.fleet.fleetfile import FleetDrone, crazyswarm2_yaml
    from cfrl.link.fleet_processes import ProcessFleet
    from cfrl.link.fleet_server import FleetServer
    from cfrl.services.outputs import write_atomic

    if isinstance(served, FleetServer | ProcessFleet):
        fleet = [FleetDrone(d.name, d.uri, (d.start[0], d.start[1], 0.0)) for d in served.drones]
    else:
        sx, sy = served.options.start
        fleet = [FleetDrone("cf1", served.uri, (sx, sy, 0.0))]
    return write_atomic(path, crazyswarm2_yaml(fleet), "--fleet-file")


def check_address(host: str, port: int) -> None:
    """ConfigError unless ``port`` is a UDP port number (0: any free one) and ``host`` an IPv4
    address or a name that resolves to one; a port already taken is found at bind time."""
    if isinstance(port, bool) or not 0 <= port <= 65535:
        raise ConfigError(f"--port {port}: a UDP port is 0 to 65535 (0: any free port)")
    if not host:
        raise ConfigError("--host: give an address to bind (127.0.0.1 for this machine only)")
    try:
        socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise ConfigError(f"--host {host!r}: not an IPv4 address or a name this machine can "
                          f"resolve ({reason})") from None
