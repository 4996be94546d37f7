"""``--live [PORT]`` and ``--log-config FILE``: what a flight streams and logs beyond cfrl's own.

``--live`` opens the Foxglove live view for a flight or for ``cfrl sim serve``; ``--log-config``
reads cfclient log configurations whose blocks a flight logs too (:func:`read_log_configs`).

Flights stream through their recorder (the same channels as the MCAP, with or without
``--log``); ``cfrl sim serve`` has no recorder of its own, so a small thread samples the
simulated drone's state estimate (and the simulator's ground truth as the ``simTruth`` block) at
50 Hz and streams it, whichever cflib program is flying it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError

SERVE_RATE_HZ = 50.0


@dataclass(frozen=True)
class ExtraBlocks:
    """cfclient log blocks a flight logs too, and the files themselves as attachments."""

    specs: tuple[Any, ...] = ()
    attachments: dict[str, bytes] = field(default_factory=dict)


def read_log_configs(paths: list[Path] | None) -> ExtraBlocks:
    """Parse every ``--log-config`` file (ConfigError naming the file) before anything flies."""
    if not paths:
        return ExtraBlocks()
    from cfrl.realdata.cfclient_logconfig import read_log_config

    specs = [read_log_config(p) for p in paths]
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ConfigError(f"two log configurations name the same block: {', '.join(names)}")
    return ExtraBlocks(tuple(specs), {f"logconfig-{Path(p).name}": Path(p).read_bytes() for p in paths})


def check_live_port(port: int, host: str = "127.0.0.1") -> None:
    """ConfigError, worded as :class:`cfrl.telemetry.live.LiveView` words it, when the live
    view could not listen on ``host``:``port`` (taken, or not a port): a TCP socket is bound
    there and closed at once (``SO_REUSEADDR``, as the view's server binds), so a command can
    refuse before it says where to point Foxglove."""
    import socket

    if isinstance(port, bool) or not 1 <= port <= 65535:
        raise ConfigError(f"--live {port}: a TCP port is 1 to 65535")
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind((host, port))
    except OSError as exc:
        raise ConfigError(f"cannot start the live view on {host}:{port}: "
                          f"{exc.strerror or exc}") from None
    finally:
        probe.close()


def open_live(port: int | None, host: str = "127.0.0.1") -> Any:
    """A started :class:`cfrl.telemetry.live.LiveView` on ``port``, or None when ``port`` is None.

    Called before connecting, so a taken port is refused before anything flies."""
    if port is None:
        return None
    from cfrl.telemetry.live import LiveView

    return LiveView(port=port, host=host)


@contextmanager
def closing_live(view: Any) -> Iterator[Any]:
    """Stop the live view (if any) when the block ends, however it ends."""
    try:
        yield view
    finally:
        if view is not None:
            view.close()


SERVE_META = {"command": "cfrl sim serve --live", "source": "sim"}


class SimStateStreamer:
    """Streams the served simulated drone's state to a live view until :meth:`stop`: through
    ``recorder`` (a fleet's drone under its prefix) or a recorder of its own on ``view``."""

    def __init__(self, board: Any, view: Any, rate_hz: float = SERVE_RATE_HZ,
                 recorder: Any = None) -> None:
        from cfrl.telemetry.recorder import FlightRecorder

        if not 0 < rate_hz <= 200:
            raise ConfigError(f"live rate must be in (0, 200] Hz, got {rate_hz}")
        self._board, self._period = board, 1.0 / rate_hz
        self._rec = recorder if recorder is not None else FlightRecorder(None, SERVE_META, live=view)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cfrl-live-serve", daemon=True)
        self.samples = 0

    def start(self) -> SimStateStreamer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._rec.close()

    def _run(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            fw = self._board.firmware  # None while the drone is off or rebooting
            if fw is not None:
                est = fw.estimator.est
                self._rec.state(list(est.pos), list(est.vel), quaternion=list(est.quat))
                self._rec.log_block("simTruth", {"simTruth.x": fw.truth_pos[0], "simTruth.y": fw.truth_pos[1],
                                                 "simTruth.z": fw.truth_pos[2]})
                self.samples += 1
            nxt += self._period
            self._stop.wait(max(0.0, nxt - time.monotonic()))


@contextmanager
def sim_live(port: int | None) -> Iterator[Any]:
    """For ``cfrl sim serve --live``: yields ``attach(server)``, which starts streaming the served
    drone once the server is up (a fleet served from this process: every drone, each under its
    own prefix and body frame, the fleet log's layout, :mod:`cfrl.telemetry.fleet_log`);
    everything stops when the block ends."""
    view = open_live(port)
    streamers: list[SimStateStreamer] = []
    fleet: list[Any] = []

    def attach(server: Any) -> None:
        if view is None:
            return
        servers = getattr(server, "servers", None)
        if not servers:
            streamers.append(SimStateStreamer(server.board, view).start())
            return
        from cfrl.telemetry.fleet_log import FleetLogWriter

        names = [d.name for d in server.drones]
        log = FleetLogWriter(None, SERVE_META, drones=names, live=view)
        fleet.append(log)
        for name, served in zip(names, servers, strict=True):
            streamers.append(SimStateStreamer(served.board, view, recorder=log.drone(name)).start())

    try:
        yield attach
    finally:
        for s in streamers:
            s.stop()
        for log in fleet:
            log.close()
        if view is not None:
            view.close()
