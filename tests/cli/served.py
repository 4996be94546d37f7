"""A simulated Crazyflie served over UDP for the CLI tests (``cfrl sim serve`` in a subprocess)."""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def served_drone(eeprom: Path, deck: str = "lighthouse", duration_s: float = 60.0) -> Iterator[str]:
    """``cfrl sim serve`` in a subprocess on a free UDP port (one simulated drone that outlives
    the cflib connections made to it): its ``udp://`` URI once it says it is serving; stopped
    with SIGTERM afterwards (a suite run as a background job hands its children SIGINT
    ignored, POSIX, so SIGINT would leave it running until killed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        [sys.executable, "-m", "cfrl.cli.main", "sim", "serve", "--port", str(port), "--deck", deck,
         "--eeprom", str(eeprom), "--duration", f"{duration_s:g}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None and "serving" in server.stdout.readline()
        yield f"udp://127.0.0.1:{port}"
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            server.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.communicate()
