"""``cfrl sim serve``: one simulated Crazyflie behind UDP, for any cflib program."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


def serve_sim(*, host: str, port: int, duration_s: float | None, stop: threading.Event,
              on_ready: Callable[[Any], None] | None = None, **options: Any) -> dict[str, Any]:
    """Validate the simulated drone's ``options`` (the fields of
    :class:`cfrl.firmware.options.SimOptions`), serve it at ``udp://host:port`` until
    ``stop`` is set or ``duration_s`` has passed; the server's summary."""
    from cfrl.firmware.options import SimOptions
    from cfrl.link.udp_server import serve

    opts = SimOptions(**options)
    return serve(opts, host=host, port=port, duration_s=duration_s, stop=stop, on_ready=on_ready)
