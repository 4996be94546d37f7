"""Keeps a hovering drone fed between streamed phases of a flight.

The firmware's commander watchdog levels the drone out 500 ms after its last streamed setpoint
and stops its motors at 2000 ms (and the supervisor then locks it until it is power-cycled).
Streamed setpoints outrank the high-level commander until a notify-setpoint-stop, so a drone
left between two streamed phases (the host judging a flight before it lands, importing a
module, a garbage-collection pause, a busy machine) falls from where it holds.  A
:class:`SetpointKeeper` resends the last streamed setpoint, unchanged, every
:data:`PERIOD_S` until the flight sends its next command.

A host that never comes back must not hold the drone in the air for ever: after
:data:`LIMIT_S` the keeper hands the drone to the high-level commander and lands it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

PERIOD_S = 0.1
"""Resend period, s: five setpoints inside the watchdog's 500 ms."""
LIMIT_S = 30.0
"""Longest the keeper holds the drone before it lands it itself, s."""

log = logging.getLogger(__name__)


class SetpointKeeper(threading.Thread):
    """Calls ``resend()`` every :data:`PERIOD_S` until :meth:`stop`; past ``limit_s`` calls
    ``land()`` once and stops.  A failing link stops it (the watchdog takes over, as for any
    lost link)."""

    def __init__(self, resend: Callable[[], None], land: Callable[[], None],
                 limit_s: float = LIMIT_S, period_s: float = PERIOD_S) -> None:
        super().__init__(name="cfrl-setpoint-keeper", daemon=True)
        self._resend = resend
        self._land = land
        self.limit_s = limit_s
        self.period_s = period_s
        self._stop_event = threading.Event()
        self._count_lock = threading.Lock()
        self._sent = 0
        self.landed_it = False

    @property
    def sent(self) -> int:
        """Setpoints resent so far."""
        with self._count_lock:
            return self._sent

    def run(self) -> None:
        waited = 0.0
        while not self._stop_event.wait(self.period_s):
            waited += self.period_s
            try:
                if waited > self.limit_s:
                    log.warning("no command from the flight for %.0f s: landing the drone", self.limit_s)
                    self._land()
                    self.landed_it = True
                    return
                # counted before it goes out: a reader that sees the drone's record hold it
                # also sees it counted
                with self._count_lock:
                    self._sent += 1
                self._resend()
            except Exception as exc:  # noqa: BLE001 - a dead link: the firmware's watchdog takes over
                log.debug("setpoint keeper stopped: %s", exc)
                return

    def stop(self) -> None:
        """Stop and wait for the thread (a resend under way finishes first)."""
        self._stop_event.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(2.0)
