"""``cfrl sim serve``: one simulated Crazyflie on a UDP port for any cflib program.

cflib's stock UDP driver (cflib ≥ 0.1.32) sends one CRTP packet per datagram (header byte,
up to 30 data bytes, no checksum, no handshake) from a fresh socket per connection.  The
server answers each datagram to its sender; log data goes to the client that started the
block, console text to the latest client.  The drone stays powered across connections (its
state, flight and supervisor included) until the server stops or a client power-cycles it
with cflib's ``PowerSwitch`` (``stm_power_cycle`` / ``reboot_to_fw``); the scan probe (one
0xFF byte) is answered, so ``cflib.crtp.scan_interfaces()`` lists a server on ports
19850–19859.

Replies are paced: cflib's socket keeps the default receive buffer (about 256 small
datagrams), so when many datagrams queue up for one client they leave ``PACE_S`` apart; each
client has its own queue, served in turn, so one client's backlog never delays another's.
Faults (:mod:`cfrl.link.faults`) apply per client address, the drop clock starting at its
first datagram.

Because the drone outlives connections, two firmware rules a client meets on a real drone show
here too: cflib's ``close_link`` sends a last zero setpoint at streaming priority, so the next
client's high-level commands are ignored until it sends ``notify_setpoint_stop``; and a drone
disconnected within 2 s of landing (still "flying" for the supervisor) trips the setpoint
watchdog and locks (power-cycle it with ``PowerSwitch``).

Garbage datagrams are ignored or answered as the firmware would; they never stop the server.
The receiving thread never waits on the simulated firmware: the scan probe and the power-switch
commands are answered from it at once (cflib waits 0.1 s for either), link-layer requests
(ping, TOCs, platform versions) without the firmware's lock, and the rest is queued for the
firmware's thread (:meth:`cfrl.firmware.firmware.Firmware.post`).

Not an open door: the server warns when bound to a non-loopback address (anyone who can reach
it can fly, reboot and rewrite the persisted parameters); each client's send queue holds at
most :data:`SEND_QUEUE_MAX` streamed datagrams (log data, console: the firmware's CRTP TX
queue; more are dropped and counted, so log blocks cannot flood a forged source address
beyond the paced rate; a reply answers one request, so it is always sent); a client silent
for :data:`CLIENT_IDLE_S` is forgotten (nothing more is sent to it), and at most
:data:`MAX_CLIENTS` are kept.
"""

from __future__ import annotations

import collections
import ipaddress
import logging
import socket
import threading
import time
from typing import Any

from cfrl.errors import LinkError
from cfrl.firmware.board import SimCrazyflie
from cfrl.firmware.options import SimOptions
from cfrl.firmware.shared_clock import SharedClock
from cfrl.link.faults import DOWN, UP, DelayLine, FaultyPipe, LinkFaults, is_streamed
from cfrl.sim.world import World

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 19850
PACE_S = 0.0002
PACE_ABOVE = 32
"""Queue depth (datagrams) above which sends are spaced by :data:`PACE_S`."""
MAX_DATAGRAM = 64
RCVBUF_BYTES = 4 << 20
CLIENT_IDLE_S = 10.0
"""A client that sent nothing for this long is forgotten (cflib pings an open link every
0.1 s; a closed one never comes back from the same socket)."""
MAX_CLIENTS = 64
SEND_QUEUE_MAX = 200
"""Datagrams waiting for one client at most (``CRTP_TX_QUEUE_SIZE`` in the firmware's crtp.c)."""
ERRORS_KEPT = 20

log = logging.getLogger("cfrl.sim")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is reachable from this machine only."""
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


class _Client:
    def __init__(self, addr: Any, opts: SimOptions, index: int, server: SimServer) -> None:
        self.addr = addr
        self.faults = LinkFaults(opts.loss, opts.latency_ms, opts.drop_after_s, opts.seed + index)
        self.last_seen = time.monotonic()
        self.up = FaultyPipe(self.faults, UP, lambda raw: server.board.receive(raw, addr),
                             server.delay)
        self.down = FaultyPipe(self.faults, DOWN, lambda raw: server._queue(raw, addr),
                               server.delay)
        # the radio chip's answers leave from the receiving thread at once (no pacing queue)
        self.down_now = FaultyPipe(self.faults, DOWN, lambda raw: server._send_now(raw, addr))


class SimServer:
    """A simulated Crazyflie behind a UDP socket: ``start()``, then ``stop()``."""

    def __init__(self, options: SimOptions | None = None, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, world: World | None = None,
                 clock: SharedClock | None = None) -> None:
        """``world``: the shared world the drone joins (else the one its options name, if any);
        ``clock``: a clock thread shared with other drones (else one of its own)."""
        self.options = options or SimOptions()
        self.host, self.port = host, port
        self._tx: dict[Any, collections.deque[bytes]] = {}
        self._tx_cv = threading.Condition()
        self.delay = DelayLine() if self.options.latency_ms > 0 else None
        self.board = SimCrazyflie(self.options, emit=self._emit, emit_now=self._emit_now,
                                  world=world, clock=clock)
        self._clients: dict[Any, _Client] = {}
        self._clients_lock = threading.Lock()
        self._next_index = 0
        self._sock: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.send_dropped = 0
        """Datagrams not sent because their client's queue was full."""
        self.clients_dropped = 0
        """Clients forgotten for being idle (or for too many clients)."""
        self.errors: list[str] = []
        """The last unexpected errors met while handling datagrams (for diagnosis)."""
        self.error_count = 0
        self.warnings: list[str] = []
        """What the operator should know about how the server is exposed."""

    @property
    def uri(self) -> str:
        return f"udp://{self.host}:{self.port}"

    def start(self, clock: bool = True) -> SimServer:
        """Bind, power the drone on and start serving (LinkError if the port is taken);
        ``clock`` False: its clock waits for ``board.start_clock()``."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise LinkError(f"cannot serve on {self.host}:{self.port}: {exc.strerror}") from exc
        sock.settimeout(0.2)
        # a burst of datagrams (a flood of garbage, a client's backlog) must not overflow the
        # kernel buffer and drop a later client's request, which cflib would wait for forever
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self._sock = sock
        self.port = sock.getsockname()[1]
        if not is_loopback(self.host):
            self.warnings.append(
                f"serving on {self.host}, not a loopback address: anyone who can reach port "
                f"{self.port} can fly, reboot and rewrite the persisted parameters of this "
                "simulated Crazyflie")
            log.warning(self.warnings[-1])
        # its name in a shared world: the URI, now that the port is known, unless named
        self.board.name = self.board.name or self.uri
        self.board.power_on(clock)
        for target, name in ((self._rx_loop, "cfrl-serve-rx"), (self._tx_loop, "cfrl-serve-tx")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        """Stop serving and power the drone off."""
        self._stop.set()
        with self._tx_cv:
            self._tx_cv.notify_all()
        for t in self._threads:
            t.join(0.5)  # both wake at least every 0.2 s
        self.board.close()  # 1.1 s at most, whatever the firmware is doing
        if self.delay is not None:
            self.delay.stop()
        if self._sock is not None:
            self._sock.close()

    def summary(self, served_s: float) -> dict[str, Any]:
        """What the server did: datagrams, boots, the drone's lateness, drops and errors."""
        board = self.board
        errors = list(self.errors) + board.errors()
        return {"uri": self.uri, "served_s": round(served_s, 3),
                "datagrams_in": self.datagrams_in, "datagrams_out": self.datagrams_out,
                "boots": board.boots, "realtime": board.lateness().as_dict(),
                "send_dropped": self.send_dropped, "clients_dropped": self.clients_dropped,
                "server_errors": self.error_count, "last_errors": errors[-5:],
                "warnings": list(self.warnings)}

    def __enter__(self) -> SimServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _client(self, addr: Any) -> _Client:
        with self._clients_lock:
            c = self._clients.get(addr)
            if c is None:
                self._forget_idle()
                if len(self._clients) >= MAX_CLIENTS:
                    oldest = min(self._clients, key=lambda a: self._clients[a].last_seen)
                    self._drop_client(oldest)
                c = _Client(addr, self.options, self._next_index, self)
                self._next_index += 1
                self._clients[addr] = c
            c.last_seen = time.monotonic()
            return c

    def _forget_idle(self) -> None:
        """Forget clients silent for :data:`CLIENT_IDLE_S` (holding ``_clients_lock``)."""
        now = time.monotonic()
        for a in [a for a, c in self._clients.items() if now - c.last_seen > CLIENT_IDLE_S]:
            self._drop_client(a)

    def _drop_client(self, addr: Any) -> None:
        del self._clients[addr]
        self.clients_dropped += 1
        with self._tx_cv:
            self._tx.pop(addr, None)

    def _emit(self, raw: bytes, addr: Any) -> None:
        if addr is None:
            return
        with self._clients_lock:
            c = self._clients.get(addr)
        if c is not None:
            c.down.send(raw)

    def _emit_now(self, raw: bytes, addr: Any) -> None:
        if addr is None:
            return
        with self._clients_lock:
            c = self._clients.get(addr)
        if c is not None:
            c.down_now.send(raw)

    def _send_now(self, raw: bytes, addr: Any) -> None:
        sock = self._sock
        if sock is None:
            return
        try:
            sock.sendto(raw, addr)
            self.datagrams_out += 1
        except OSError:
            pass  # the client's socket is gone

    def _record_error(self, text: str) -> None:
        self.error_count += 1
        self.errors.append(text)
        del self.errors[:-ERRORS_KEPT]
        if self.error_count <= 5 or self.error_count % 1000 == 0:
            log.warning("sim server (error %d): %s", self.error_count, text)

    def _rx_loop(self) -> None:
        sock = self._sock
        assert sock is not None
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue  # e.g. an ICMP port-unreachable from a client that went away
            self.datagrams_in += 1
            if not data:
                continue
            try:
                self._client(addr).up.send(data)
            except Exception as exc:  # the server must outlive any packet
                self._record_error(f"{data.hex()}: {type(exc).__name__}: {exc}")

    def _queue(self, raw: bytes, addr: Any) -> None:
        with self._tx_cv:
            q = self._tx.setdefault(addr, collections.deque())
            if len(q) >= SEND_QUEUE_MAX and is_streamed(raw, DOWN):
                # the firmware's TX queue is full: a log sample or console line is not sent
                # (a reply is, later: it answers a request the client made and waits for)
                self.send_dropped += 1
                return
            q.append(raw)
            self._tx_cv.notify()

    def _tx_loop(self) -> None:
        sock = self._sock
        assert sock is not None
        swept = time.monotonic()
        while True:
            if time.monotonic() - swept > 1.0:
                swept = time.monotonic()
                with self._clients_lock:
                    self._forget_idle()
            with self._tx_cv:
                while not self._stop.is_set() and not any(self._tx.values()):
                    self._tx_cv.wait(0.2)
                    if time.monotonic() - swept > 1.0:
                        break
                if self._stop.is_set():
                    return
                # one datagram per client per round: a client with a backlog (or a dead one)
                # never holds up the others
                batch = [(addr, q.popleft(), len(q)) for addr, q in self._tx.items() if q]
                for addr in [a for a, q in self._tx.items() if not q]:
                    del self._tx[addr]
            for addr, raw, _left in batch:
                try:
                    sock.sendto(raw, addr)
                    self.datagrams_out += 1
                except OSError:
                    pass  # the client's socket is gone; it will not read replies anyway
            if batch and max(left for _, _, left in batch) > PACE_ABOVE:
                time.sleep(PACE_S)  # let a client with a backlog drain its socket

def serve(options: SimOptions, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
          duration_s: float | None = None, stop: threading.Event | None = None,
          on_ready: Any = None) -> dict[str, Any]:
    """Serve until ``stop`` is set, ``duration_s`` passes or Ctrl-C; return a summary.

    ``on_ready(server)`` is called once the port is bound and the drone powered on.
    """
    return serve_until(SimServer(options, host, port), duration_s, stop, on_ready)


def serve_until(server: Any, duration_s: float | None = None, stop: threading.Event | None = None,
                on_ready: Any = None) -> dict[str, Any]:
    """Start ``server`` (a :class:`SimServer` or anything with its ``start``/``stop``/
    ``summary``), serve until ``stop`` is set, ``duration_s`` passes or Ctrl-C, stop it; its
    summary.  ``on_ready(server)`` is called once it has started."""
    stop = stop or threading.Event()
    server.start()
    started = time.monotonic()
    try:
        if on_ready is not None:
            on_ready(server)
        while not stop.is_set():
            left = None if duration_s is None else duration_s - (time.monotonic() - started)
            if left is not None and left <= 0:
                break
            stop.wait(0.2 if left is None else min(0.2, left))
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    summary: dict[str, Any] = server.summary(time.monotonic() - started)
    return summary
