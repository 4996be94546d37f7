"""Connect to a Crazyflie through cflib, with timeouts, and notice when the link is lost.

cflib's ``SyncCrazyflie.open_link`` waits forever for an answer; a drone that is off or a
server that is not running would hang the tool.  :func:`connect` drives the plain
``Crazyflie`` object and waits on its callbacks with a deadline instead.
"""

from __future__ import annotations

import contextlib
import io
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qsl, urlencode, urlsplit

import cflib.crtp
from cflib.crazyflie import Crazyflie

from cfrl.errors import ConfigError, LinkError

DECKS = ("flow", "lighthouse", "none", "any")
"""Positioning decks a flight command can ask for (``any``: whichever of Flow or Lighthouse the
drone has, at least one)."""

DECK_PARAMS = {"flow": "deck.bcFlow2", "lighthouse": "deck.bcLighthouse4"}
"""The firmware's read-only deck-presence parameters (1 when the deck is detected)."""

_drivers_lock = threading.Lock()
_drivers_ready = False


def ensure_drivers() -> None:
    """Initialise cflib's link drivers once, plus cfrl's ``sim://`` driver."""
    global _drivers_ready
    with _drivers_lock:
        if _drivers_ready:
            return
        # init_drivers appends to cflib.crtp.CLASSES on every call: guard it.
        cflib.crtp.init_drivers()
        try:
            import cfrl.link as sim_link
        except ImportError as exc:  # the simulator is part of cfrl; a broken install lacks it
            raise LinkError(f"the sim:// driver is not available ({exc})") from exc
        sim_link.register()
        _drivers_ready = True


def uri_for_deck(uri: str, deck: str | None) -> str:
    """``uri`` with ``deck=<deck>`` added when it is a ``sim://`` URI that names no deck.

    So ``cfrl fly helix --deck lighthouse`` flies a Lighthouse drone out of the box, while an
    explicit ``sim://?deck=flow`` is left alone (and preflight then refuses the mismatch).
    Other URIs are returned unchanged: a real drone has the deck it has.
    """
    if deck is None or deck == "any" or not uri.startswith("sim://"):
        return uri
    if deck not in DECKS:
        raise ConfigError(f"deck must be one of {', '.join(DECKS)}, got {deck!r}")
    parts = urlsplit(uri)
    query = parse_qsl(parts.query, keep_blank_values=True)
    if any(k == "deck" for k, _ in query):
        return uri
    query.append(("deck", deck))
    return f"sim://{parts.netloc}{parts.path}?{urlencode(query, safe=',/')}"


def _toc_cache_dir() -> str | None:
    # The TOC download takes seconds over a radio; cflib caches it by CRC.
    env = os.environ.get("CFRL_TOC_CACHE")
    if env == "":
        return None
    path = Path(env) if env else Path.home() / ".cache" / "cfrl" / "toc"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return str(path)


@dataclass
class Drone:
    """A connected Crazyflie: the cflib object plus link-loss bookkeeping.

    ``lost`` is set by cflib's ``connection_lost`` callback (a driver error); a link that
    simply goes quiet is noticed by the flight loop from the telemetry age instead.
    """

    cf: Crazyflie
    uri: str
    connect_s: float
    lost: threading.Event = field(default_factory=threading.Event)
    lost_reason: str = ""

    @property
    def protocol_version(self) -> int:
        """The firmware's CRTP protocol version."""
        return int(self.cf.platform.get_protocol_version())

    def received_setpoints(self) -> list[tuple[int, tuple[float, ...]]] | None:
        """On ``sim://``: (onboard ms, position m) of each streamed setpoint the drone took, in
        order, as the simulated firmware recorded it on its own clock; None on other links."""
        import cfrl.link as sim_link

        return sim_link.sim_setpoint_journal(self.cf)

    def received_hl_commands(self) -> list[tuple[int, int, int]] | None:
        """On ``sim://``: (onboard ms, command byte, errno) of each high-level command the drone
        ran, in order, on its own clock; None on other links."""
        import cfrl.link as sim_link

        return sim_link.sim_hl_journal(self.cf)

    def check_link(self) -> None:
        """Raise :class:`LinkError` if cflib reported the link lost."""
        if self.lost.is_set():
            raise LinkError(f"link to {self.uri} lost: {self.lost_reason or 'driver error'}")

    def _on_lost(self, uri: str, msg: str) -> None:
        self.lost_reason = str(msg).strip().splitlines()[0] if msg else "driver error"
        self.lost.set()

    def close(self, timeout_s: float = 3.0) -> None:
        """Close the link; never blocks longer than ``timeout_s``."""
        # close_link joins cflib's threads; a wedged driver must not hang the tool.
        t = threading.Thread(target=self._close_quietly, name="cfrl-close-link", daemon=True)
        t.start()
        t.join(timeout_s)

    def _close_quietly(self) -> None:
        try:
            self.cf.close_link()
        except Exception:  # noqa: BLE001 - closing a dead link may fail in many ways
            pass


URI_FORMS = "radio://DONGLE/CHANNEL[/RATE[/ADDRESS]], usb://N, udp://HOST:PORT or sim://[?options]"
_SCHEMES = ("radio", "usb", "udp", "sim", "serial", "tcp", "prrt")
"""cflib's link drivers' schemes, and cfrl's ``sim``."""


def check_uri(uri: str) -> None:
    """:class:`ConfigError` for a URI no link driver could take (bad input, exit 2): an
    unknown scheme, a UDP URI without a host or a numeric port, a radio URI whose channel,
    data rate or address cannot be read.  A well-formed URI that nothing answers is found
    when connecting (:class:`LinkError`, exit 4)."""
    try:
        parts = urlsplit(uri)
        scheme = parts.scheme.lower()
        if "://" not in uri or scheme not in _SCHEMES:
            raise ValueError("not a Crazyflie URI")
        if scheme == "udp":
            if not parts.hostname:
                raise ValueError("no host")
            if parts.port is None:  # .port raises ValueError for a non-numeric or huge port
                raise ValueError("no port")
            if parts.port == 0:
                raise ValueError("port 0")
        elif scheme == "radio":
            _check_radio(parts.netloc, parts.path)
        elif scheme == "usb" and not parts.netloc.isdigit():
            raise ValueError("the USB device is a number")
    except ValueError as exc:
        raise ConfigError(f"{uri!r} is not a well-formed URI ({exc}); give {URI_FORMS}") from None


def _check_radio(netloc: str, path: str) -> None:
    """cflib's ``RadioDriver.parse_uri`` rules: a dongle index or serial, then a channel
    0-125, a data rate 250K/1M/2M and a hex address of up to 10 digits, each optional."""
    if not netloc or not netloc.isalnum():
        raise ValueError("the dongle is a number or a serial")
    fields = [f for f in path.strip("/").split("/")] if path.strip("/") else []
    if len(fields) > 3:
        raise ValueError("too many path parts")
    if fields and not (fields[0].isdigit() and int(fields[0]) <= 125):
        raise ValueError(f"channel {fields[0]!r} is not 0-125")
    if len(fields) > 1 and fields[1] not in ("250K", "1M", "2M"):
        raise ValueError(f"data rate {fields[1]!r} is not 250K, 1M or 2M")
    if len(fields) > 2:
        addr = fields[2]
        if not (0 < len(addr) <= 10 and all(c in "0123456789abcdefABCDEF" for c in addr)):
            raise ValueError(f"address {addr!r} is not up to 10 hex digits")


def connect(uri: str, timeout_s: float = 20.0) -> Drone:
    """Open ``uri``, download the TOCs and every parameter value; raise :class:`LinkError`
    if that does not finish within ``timeout_s`` seconds (:class:`ConfigError` at once for a
    malformed URI, :func:`check_uri`)."""
    check_uri(uri)
    ensure_drivers()
    cf = Crazyflie(rw_cache=_toc_cache_dir())
    done = threading.Event()
    failure: list[str] = []

    def on_failed(link_uri: str, msg: str) -> None:
        failure.append(str(msg).strip().splitlines()[0] if msg else "connection failed")
        done.set()

    def on_full(link_uri: str) -> None:
        done.set()

    cf.connection_failed.add_callback(on_failed)
    cf.fully_connected.add_callback(on_full)
    t0 = time.monotonic()
    cf.open_link(uri)
    ok = done.wait(timeout_s)
    cf.connection_failed.remove_callback(on_failed)
    cf.fully_connected.remove_callback(on_full)
    if failure or not ok:
        drone = Drone(cf=cf, uri=uri, connect_s=time.monotonic() - t0)
        drone.close()
        if failure:
            raise LinkError(f"cannot connect to {uri}: {failure[0]}")
        raise LinkError(f"no complete answer from {uri} within {timeout_s:g} s "
                        "(is the drone on, the radio plugged in, or `cfrl sim serve` running?)")
    drone = Drone(cf=cf, uri=uri, connect_s=time.monotonic() - t0)
    cf.connection_lost.add_callback(drone._on_lost)
    return drone


@contextmanager
def connected(uri: str, timeout_s: float = 20.0) -> Iterator[Drone]:
    """:func:`connect` as a context manager that always closes the link."""
    drone = connect(uri, timeout_s)
    try:
        yield drone
    finally:
        drone.close()


@dataclass(frozen=True)
class ScanResult:
    """Reachable URIs, and what interfaces said when they could not be scanned."""

    uris: list[str]
    notes: list[str]


def scan(timeout_s: float = 5.0) -> ScanResult:
    """URIs of reachable drones on every interface cflib knows (radio, USB, UDP servers).

    An interface that fails (no Crazyradio plugged in) is noted rather than fatal.
    """
    ensure_drivers()
    found: list[str] = []
    notes: list[str] = []
    deadline = time.monotonic() + timeout_s
    for driver_class in list(cflib.crtp.CLASSES):
        if time.monotonic() > deadline:
            notes.append("scan time limit reached; later interfaces skipped")
            break
        text = io.StringIO()
        try:
            # cflib's radio driver prints its "no dongle" error to stdout: keep stdout for
            # the command's own output (--json).
            with contextlib.redirect_stdout(text):
                hits = driver_class().scan_interface(None)
        except Exception as exc:  # noqa: BLE001 - a missing dongle or USB permission is not an error here
            notes.append(f"{driver_class.__name__}: {exc}")
            continue
        notes += [f"{driver_class.__name__}: {line}" for line in text.getvalue().splitlines() if line]
        for hit in hits or []:
            uri = hit[0] if isinstance(hit, list | tuple) else str(hit)
            if uri and uri not in found:
                found.append(uri)
    return ScanResult(uris=found, notes=notes)
