"""``cfrl sim serve --drones N --processes K``: a served fleet split over K worker processes.

One interpreter runs one tick at a time (its lock), so a fleet whose ticks need more than one
core cannot keep real time in one process (``bench/fleet_scale.py``).  :class:`ProcessFleet`
serves drone ``i`` from worker ``i % K`` (a :class:`~cfrl.link.fleet_server.FleetServer` over
its share of the drones, each still on ``PORT + i`` with its own EEPROM and seed), and the
workers share one world through shared memory (:class:`~cfrl.sim.world.SharedPositions`): each
worker compares its own drones with every drone, so the least of the workers' closest
approaches is the fleet's.  It has the interface of a ``FleetServer`` (``start``, ``stop``,
``summary``, ``drones``, ``uri``); the drones' boards live in the workers, so there is no
``board`` to stream live.

Workers are spawned (a fresh interpreter each, no forked threads), ignore Ctrl-C (the parent
stops them), report their URIs once their ports are bound and their drones powered, and hand
back their summary when told to stop.
"""

from __future__ import annotations

import multiprocessing
import queue
import signal
import time
from typing import Any

from cfrl.errors import LinkError
from cfrl.firmware.options import SimOptions
from cfrl.link.fleet_server import FleetServer, ServedDrone, check_fleet
from cfrl.link.udp_server import DEFAULT_HOST, DEFAULT_PORT
from cfrl.sim.world import SharedPositions

START_TIMEOUT_S = 120.0
"""How long a worker may take to import, bind and power its drones on (a loaded host)."""
STOP_TIMEOUT_S = 20.0
STOP_POLL_S = 0.1
"""How often a worker looks at the stop flag, and the parent at the workers, s."""


def _worker(options: SimOptions, n: int, indices: list[int], host: str, port: int, spacing: float,
            clock: str, slots_name: str, out: Any, stop: Any) -> None:
    """One worker's life: serve ``indices`` of the ``n`` drones until ``stop`` is set."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the group: the parent decides
    slots = SharedPositions(n, slots_name)
    try:
        try:
            server = FleetServer(options, n, host, port, spacing, clock, indices, slots).start()
        except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
            out.put(("error", indices, f"{exc}"))
            return
        try:
            out.put(("ready", indices, [(d.name, d.uri, d.start, str(d.eeprom)) for d in server.drones]))
            while not stop.value:
                time.sleep(STOP_POLL_S)
        finally:
            server.stop()
        out.put(("summary", indices, server.summary(0.0)))
    finally:
        slots.close()


class ProcessFleet:
    """N simulated drones served by K worker processes in one world (see the module)."""

    def __init__(self, options: SimOptions, n: int, processes: int, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, spacing: float = 0.5, clock: str = "threads") -> None:
        check_fleet(n, port, spacing, clock, processes)
        self.options, self.n, self.k = options, n, processes
        self.host, self.port, self.spacing, self.clock = host, port, spacing, clock
        self.groups = [list(range(w, n, processes)) for w in range(processes)]
        self._ctx = multiprocessing.get_context("spawn")
        self._out: Any = self._ctx.Queue()
        # a shared flag, not a multiprocessing Event: Event.set() waits for every waiter to
        # wake, and hangs for ever when a worker died waiting (a SIGTERM to the process group)
        self._stop: Any = self._ctx.RawValue("b", 0)
        self._procs: list[Any] = []
        self._slots: SharedPositions | None = None
        self._drones: dict[int, ServedDrone] = {}
        self._summaries: dict[int, dict[str, Any]] = {}
        self.warnings: list[str] = []

    def start(self) -> ProcessFleet:
        """Spawn the workers and wait until every drone is served (LinkError with the first
        worker's reason when one cannot start; the others are stopped again)."""
        self._slots = SharedPositions(self.n)
        for g in self.groups:
            p = self._ctx.Process(target=_worker, name=f"cfrl-serve-worker-{g[0]}", daemon=True,
                                  args=(self.options, self.n, g, self.host, self.port, self.spacing,
                                        self.clock, self._slots.name, self._out, self._stop))
            p.start()
            self._procs.append(p)
        waiting = len(self.groups)
        try:
            while waiting:
                kind, indices, body = self._out.get(timeout=START_TIMEOUT_S)
                if kind == "error":
                    raise LinkError(f"drones {', '.join(f'cf{i + 1}' for i in indices)}: {body}")
                for i, (name, uri, start, eeprom) in zip(indices, body, strict=True):
                    self._drones[i] = ServedDrone(name, uri, tuple(start), eeprom)  # type: ignore[arg-type]
                waiting -= 1
        except queue.Empty:
            self.stop()
            raise LinkError(f"a serving worker did not start within {START_TIMEOUT_S:g} s") from None
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop every worker (each hands back its summary) and free the shared memory; a worker
        that died (killed with its process group) owes no summary and holds nothing up."""
        self._stop.value = 1
        owed = len(self._drones_by_worker())
        deadline = time.monotonic() + STOP_TIMEOUT_S
        while len(self._summaries) < owed and time.monotonic() < deadline:
            try:
                kind, indices, body = self._out.get(timeout=STOP_POLL_S)
            except queue.Empty:
                if all(p.exitcode is not None for p in self._procs):
                    self._drain()  # nobody left to report: take what they put before exiting
                    break
                continue
            if kind == "summary":
                self._summaries[indices[0]] = body
        for p in self._procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.exitcode is None:
                p.terminate()
        if self._slots is not None:
            self._slots.close()
            self._slots.unlink()
            self._slots = None

    def _drain(self) -> None:
        """The summaries still in the queue's pipe after their workers exited."""
        while True:
            try:
                kind, indices, body = self._out.get(timeout=1.0)
            except queue.Empty:
                return
            if kind == "summary":
                self._summaries[indices[0]] = body

    def _drones_by_worker(self) -> list[list[int]]:
        """The groups whose drones all started (those that owe a summary)."""
        return [g for g in self.groups if all(i in self._drones for i in g)]

    @property
    def drones(self) -> list[ServedDrone]:
        return [self._drones[i] for i in sorted(self._drones)]

    @property
    def uri(self) -> str:
        return self.drones[0].uri

    def summary(self, served_s: float) -> dict[str, Any]:
        """As :meth:`FleetServer.summary`, the workers' rows in drone order and the least of
        their closest approaches."""
        rows: dict[int, dict[str, Any]] = {}
        closest: dict[str, Any] | None = None
        for g, s in ((g, self._summaries.get(g[0])) for g in self.groups):
            if s is None:
                continue
            for i, row in zip(g, s["drones"], strict=True):
                rows[i] = dict(row, served_s=round(served_s, 3))
            c = s["closest"]
            if c["distance_m"] is not None and (closest is None or c["distance_m"] < closest["distance_m"]):
                closest = c
        empty = {"distance_m": None, "pair": None, "onboard_ms": None, "world_s": None,
                 "positions_m": None}
        return {"served_s": round(served_s, 3), "drones": [rows[i] for i in sorted(rows)],
                "closest": closest or empty, "clock": self.clock, "processes": self.k,
                "spacing_m": self.spacing, "warnings": list(self.warnings)}

    def __enter__(self) -> ProcessFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


__all__ = ["ProcessFleet"]
