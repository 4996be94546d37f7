"""What joins the flights of a fleet, at flight time: one abort request for all, one start line.

:class:`FleetSignal` is the abort every drone's session checks before each setpoint (it is an
:class:`~cfrl.flight.safety.InterruptGuard`, so a session takes it where it takes its Ctrl-C
guard); :class:`StartLine` holds each drone at its trajectory's start until every drone is
there, then gives one start time.  Used by :mod:`cfrl.services.fleet_flight`.  SI units: m, s.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from cfrl.errors import FlightError, SafetyAbort
from cfrl.flight.safety import InterruptGuard
from cfrl.flight.session import FlightSession

START_LEAD_S = 0.1
"""How far ahead of the last drone's arrival the shared start is set, s: every drone's hold
loop (one setpoint period, 20 ms at 50 Hz) sees it before it comes."""
START_WAIT_S = 30.0
"""The longest a drone holds at the start line for the others, s (a take-off itself times
out sooner, and a drone that fails trips the abort, so this only catches the unforeseen)."""

class FleetAbort(SafetyAbort):
    """Another drone of the fleet failed, or the operator interrupted: this one lands."""


class SeparationAbort(FleetAbort):
    """Two drones came closer than the minimum separation: every drone lands."""


class FleetSignal(InterruptGuard):
    """The fleet's one abort request, shared by every drone's session (see the module).

    The first :meth:`trip` wins: its reason is what every session raises and what the
    command reports."""

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.Lock()
        self.reason = ""
        self.by: str | None = None
        """The drone whose own failure tripped it (None: Ctrl-C or the guard)."""
        self.kind: type[FleetAbort] = FleetAbort
        self.hard = False
        """A second Ctrl-C: motors off rather than land."""

    def trip(self, reason: str, by: str | None = None, kind: type[FleetAbort] = FleetAbort) -> bool:
        """Ask every drone to land, for ``reason``; False when it was already tripped."""
        with self._lock:
            if self.requested.is_set():
                return False
            self.reason, self.by, self.kind = reason, by, kind
            self.requested.set()
            return True

    def exception(self) -> BaseException:
        if self.hard:
            return KeyboardInterrupt()  # the session's response to a second Ctrl-C: motors off
        return self.kind(self.reason)


class StartLine:
    """Every drone holds the trajectory's start until all are there; then one start time."""

    def __init__(self, names: list[str], lead_s: float = START_LEAD_S) -> None:
        self._names = set(names)
        self._here: set[str] = set()
        self._lock = threading.Lock()
        self.lead_s = lead_s
        self.go_mono: float | None = None
        """The shared start, on the host's monotonic clock, once every drone has arrived."""

    def arrive(self, name: str) -> None:
        with self._lock:
            self._here.add(name)
            if self.go_mono is None and self._here >= self._names:
                self.go_mono = time.monotonic() + self.lead_s

    def withdraw(self, name: str) -> None:
        """``name`` will not come (it failed): the others start without it."""
        with self._lock:
            self._names.discard(name)
            if self.go_mono is None and self._here and self._here >= self._names:
                self.go_mono = time.monotonic() + self.lead_s

    def missing(self) -> list[str]:
        with self._lock:
            return sorted(self._names - self._here)

    def hold(self, name: str, session: FlightSession, start: np.ndarray, timeout_s: float) -> None:
        """Stream ``start`` (m) as the setpoint until the shared start time (the safety monitor,
        the fleet's abort among it, checked before each one); FlightError after ``timeout_s``."""
        self.arrive(name)
        session.event("start_line", f"{name} at the start, waiting for {', '.join(self.missing()) or 'none'}")
        period = 1.0 / session.rate_hz
        deadline = time.monotonic() + timeout_s
        zero = np.zeros(3)
        while True:
            session.check(True)
            now = time.monotonic()
            go = self.go_mono
            if go is not None and now >= go:
                session.event("start_line", "all drones at the start: go")
                return
            if now > deadline:
                raise FlightError(f"waited {timeout_s:g} s at the start for {', '.join(self.missing())}")
            session.send(start, zero, zero)
            time.sleep(max(0.0, min(period, (go - now) if go is not None else period)))
