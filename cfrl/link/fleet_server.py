"""``cfrl sim serve --drones N``: N simulated Crazyflies from one process, one UDP port each.

Each drone is a whole :class:`~cfrl.link.udp_server.SimServer` of its own (its own firmware, 1 kHz
clock thread, socket, EEPROM file and noise seed), at ``udp://HOST:PORT+i``: cflib's UDP driver
addresses one drone per port, as a Crazyradio addresses one per radio address.  They share one
:class:`~cfrl.sim.world.World`, which keeps their closest approach; each stands on the floor at
its place of a grid (:func:`grid_positions`), so a fleet file written from
:attr:`FleetServer.drones` gives crazyswarm2's ``initial_position`` of each.

What each drone gets from the one set of options (:func:`drone_options`): its start, the
world, ``seed + i`` (so the drones' sensor noise is not one and the same draw; drone 0 keeps the
seed), and with more than one drone its own EEPROM file beside the given one
(:func:`eeprom_path`), as each real drone has its own EEPROM.

All the drones' clocks run in this one interpreter: each tick takes the interpreter lock, so how
many drones one process keeps in real time depends on the host (``bench/fleet_scale.py``
measures it; every drone's lateness is in :meth:`FleetServer.summary`).  ``clock``: ``shared``
runs every drone's ticks from one thread (:mod:`cfrl.firmware.shared_clock`: one timed wake-up
per 2 ms for the fleet, no contention between drone threads); ``threads`` gives each drone the
clock thread a lone drone has (``RealtimeLoop``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError
from cfrl.firmware.eeprom import default_path
from cfrl.firmware.options import START_MAX_M, SimOptions
from cfrl.firmware.shared_clock import SharedClock
from cfrl.link.udp_server import DEFAULT_HOST, DEFAULT_PORT, SimServer
from cfrl.sim.world import SharedPositions, World

CLOCKS = ("threads", "shared")
MAX_DRONES = 64
"""Drones one server serves at most (a lab's fleet; each is a clock thread and a socket)."""


@dataclass(frozen=True)
class ServedDrone:
    """One drone of a served fleet: its name, link URI and start on the floor (m, world)."""

    name: str
    uri: str
    start: tuple[float, float]
    eeprom: Path


def grid_positions(n: int, spacing: float) -> list[tuple[float, float]]:
    """``n`` floor positions (x, y m), ``spacing`` apart on a grid of ⌈√n⌉ columns along x,
    filled row by row from the origin (two drones: a line along x)."""
    cols = math.ceil(math.sqrt(n))
    return [((i % cols) * spacing, (i // cols) * spacing) for i in range(n)]


def eeprom_path(base: Path | None, index: int, n: int) -> Path:
    """Drone ``index``'s EEPROM file of ``n``: the given file (or the default one) for one drone,
    else ``NAME-cfK.SUFFIX`` beside it (K = index + 1, the drone's name in the fleet file)."""
    p = Path(base) if base is not None else default_path()
    if n == 1:
        return p
    return p.with_name(f"{p.stem}-cf{index + 1}{p.suffix}")


def check_fleet(n: int, port: int, spacing: float, clock: str = "threads", processes: int = 1) -> None:
    """ConfigError unless ``n`` drones fit: 1 to :data:`MAX_DRONES`, ports ``port`` to
    ``port + n - 1`` within 1–65535 (``port`` 0: any free ports), a finite positive spacing
    whose grid stays within the start limits, a clock of :data:`CLOCKS`, 1 to ``n`` processes."""
    if clock not in CLOCKS:
        raise ConfigError(f"--clock {clock!r}: choose one of {', '.join(CLOCKS)}")
    if isinstance(processes, bool) or not 1 <= processes <= max(n, 1):
        raise ConfigError(f"--processes {processes}: give 1 to --drones ({n}) worker processes")
    if isinstance(n, bool) or not 1 <= n <= MAX_DRONES:
        raise ConfigError(f"--drones {n}: serve 1 to {MAX_DRONES} drones")
    if port != 0 and port + n - 1 > 65535:
        raise ConfigError(f"--port {port} with --drones {n}: the ports {port}-{port + n - 1} "
                          "pass 65535; give a lower --port (or 0 for any free ports)")
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ConfigError(f"--spacing {spacing:g}: give a positive distance between drones, m")
    # a second drone stands one spacing from the first: a spacing past the start limit can serve
    # no fleet (with one drone it is unused, and still a typo)
    if spacing > START_MAX_M:
        raise ConfigError(f"--spacing {spacing:g}: a second drone would start {spacing:g} m from the "
                          f"first, beyond ±{START_MAX_M:g} m")
    far = max(max(abs(x), abs(y)) for x, y in grid_positions(n, spacing))
    if far > START_MAX_M:
        raise ConfigError(f"--spacing {spacing:g} with --drones {n}: the grid reaches {far:g} m, "
                          f"beyond ±{START_MAX_M:g} m")


def drone_options(options: SimOptions, index: int, n: int, spacing: float) -> SimOptions:
    """Drone ``index``'s options of a fleet of ``n`` (see the module)."""
    seed = (options.seed + index) % 2**32
    return options.with_changes(start=grid_positions(n, spacing)[index], seed=seed,
                                eeprom=eeprom_path(options.eeprom, index, n))


class FleetServer:
    """N :class:`SimServer` in one shared world: ``start()``, then ``stop()``."""

    def __init__(self, options: SimOptions, n: int, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, spacing: float = 0.5, clock: str = "threads",
                 indices: list[int] | None = None, slots: SharedPositions | None = None) -> None:
        """``indices``: serve only these drones of the ``n`` (a worker of :class:`ProcessFleet`),
        in a world spanning processes through ``slots``."""
        check_fleet(n, port, spacing, clock)
        self.clock = SharedClock() if clock == "shared" else None
        self.options, self.n, self.host, self.port, self.spacing = options, n, host, port, spacing
        self.indices = list(range(n)) if indices is None else list(indices)
        self.world = World(f"serve:{host}:{port}")
        """This fleet's world: its own object, not the process's registry (two fleets served
        in one process, as tests do, do not meet)."""
        if slots is not None:
            self.world.add_slots([f"cf{i + 1}" for i in range(n)], slots, set(self.indices))
        self.servers = [SimServer(drone_options(options, i, n, spacing), host,
                                  port + i if port else 0, world=self.world, clock=self.clock)
                        for i in self.indices]
        for i, s in zip(self.indices, self.servers, strict=True):
            s.board.name = f"cf{i + 1}"  # its name in the world and in the fleet file
        self.warnings: list[str] = []
        self._onboard_ms = [0] * len(self.indices)
        """Each drone's onboard ms simulated, read at :meth:`stop`."""

    def start(self) -> FleetServer:
        """Bind every port and power every drone on (LinkError naming the first port taken;
        the drones already started are stopped again)."""
        started: list[SimServer] = []
        try:
            for s in self.servers:
                started.append(s.start(clock=False))
        except BaseException:
            for s in started:
                s.stop()
            if self.clock is not None:
                self.clock.close()
            raise
        # every drone booted: their clocks start together (none ran while another booted)
        for s in self.servers:
            s.board.start_clock()
        self.warnings = list(dict.fromkeys(w for s in self.servers for w in s.warnings))
        return self

    def stop(self) -> None:
        """Stop serving and power every drone off (each one's onboard ms kept for the summary)."""
        for i, s in enumerate(self.servers):
            fw = s.board.firmware
            if fw is not None:
                self._onboard_ms[i] = fw.now_ms
        for s in self.servers:
            s.stop()
        if self.clock is not None:
            self.clock.close()

    @property
    def drones(self) -> list[ServedDrone]:
        """The served drones, ``cf1``… in port order (their URIs once started)."""
        return [ServedDrone(f"cf{i + 1}", s.uri, s.options.start, s.options.eeprom or default_path())
                for i, s in zip(self.indices, self.servers, strict=True)]

    @property
    def uri(self) -> str:
        """The first drone's URI (the address a one-drone client would use)."""
        return self.servers[0].uri

    @property
    def board(self) -> Any:
        """The first drone's board (what a one-drone live view streams)."""
        return self.servers[0].board

    def summary(self, served_s: float) -> dict[str, Any]:
        """Each drone's server summary (its URI, start, EEPROM and lateness among them) and the
        world's closest approach."""
        world = self.world.report()
        rows = []
        for i, (d, s) in enumerate(zip(self.drones, self.servers, strict=True)):
            row = s.summary(served_s)
            row.update(name=d.name, start_m=list(d.start), eeprom=str(d.eeprom),
                       onboard_ms=self._onboard_ms[i])
            rows.append(row)
        closest = world["closest"]
        return {"served_s": round(served_s, 3), "drones": rows, "closest": closest,
                "clock": "shared" if self.clock is not None else "threads",
                "spacing_m": self.spacing, "warnings": list(self.warnings)}

    def __enter__(self) -> FleetServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


__all__ = ["CLOCKS", "MAX_DRONES", "FleetServer", "ServedDrone", "check_fleet", "drone_options",
           "eeprom_path", "grid_positions"]
