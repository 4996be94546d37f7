"""``cfrl sim serve``: one simulated Crazyflie behind UDP, for any cflib program."""

from __future__ import annotations

import math
import socket
import threading
from collections.abc import Callable
from typing import Any

from cfrl.errors import ConfigError


def serve_sim(*, host: str, port: int, duration_s: float | None, stop: threading.Event,
              on_ready: Callable[[Any], None] | None = None, **options: Any) -> dict[str, Any]:
    """Validate the simulated drone's ``options`` (the fields of
    :class:`cfrl.firmware.options.SimOptions`), serve it at ``udp://host:port`` until
    ``stop`` is set or ``duration_s`` has passed; the server's summary."""
    from cfrl.firmware.options import SimOptions
    from cfrl.link.udp_server import serve

    check_address(host, port)
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"--duration {duration_s:g}: give a positive number of seconds "
                          "(or leave it out to serve until Ctrl-C)")
    opts = SimOptions(**options)
    opts.check_files()
    return serve(opts, host=host, port=port, duration_s=duration_s, stop=stop, on_ready=on_ready)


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
