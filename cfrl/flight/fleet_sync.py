"""What joins the flights of a fleet, at flight time: one abort request for all, one start line.

:class:`FleetSignal` is the abort every drone's session checks before each setpoint (it is an
:class:`~cfrl.flight.safety.InterruptGuard`, so a session takes it where it takes its Ctrl-C
guard); :class:`StartLine` holds each drone at its trajectory's start until every drone is
there, then gives one start time; :class:`SeparationGuard` trips the abort when two drones'
estimates come too close.  Used by :mod:`cfrl.services.fleet_flight`.  SI units: m, s.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.errors import FlightError, SafetyAbort
from cfrl.flight.safety import InterruptGuard
from cfrl.flight.session import FlightSession

START_LEAD_S = 0.1
"""How far ahead of the last drone's arrival the shared start is set, s: every drone's hold
loop (one setpoint period, 20 ms at 50 Hz) sees it before it comes."""
GUARD_PERIOD_S = 0.01
"""The separation guard reads the estimates at 100 Hz, the state blocks' rate."""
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

    def wait_on_floor(self, name: str, session: FlightSession, timeout_s: float) -> None:
        """Wait, standing (nothing streamed: a drone on the floor needs no setpoint), until the
        shared start time, the safety monitor checked every 20 ms; FlightError after
        ``timeout_s``.  For flights that lift the drone themselves (a hover policy)."""
        self._wait_unfed(name, session, timeout_s, "on the floor", "all drones ready: go")

    def wait_in_hover(self, name: str, session: FlightSession, timeout_s: float) -> None:
        """As :meth:`wait_on_floor`, hovering where the high-level commander put it (its
        planner holds the drone itself, so nothing is streamed): for uploaded trajectories."""
        self._wait_unfed(name, session, timeout_s, "at the start", "all drones at the start: go")

    def _wait_unfed(self, name: str, session: FlightSession, timeout_s: float, where: str,
                    go_text: str) -> None:
        self.arrive(name)
        session.event("start_line", f"{name} {where}, waiting for {', '.join(self.missing()) or 'none'}")
        deadline = time.monotonic() + timeout_s
        while True:
            session.check(True)
            now = time.monotonic()
            go = self.go_mono
            if go is not None and now >= go:
                session.event("start_line", go_text)
                return
            if now > deadline:
                raise FlightError(f"waited {timeout_s:g} s at the start for {', '.join(self.missing())}")
            time.sleep(max(0.0, min(0.02, (go - now) if go is not None else 0.02)))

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


@dataclass
class SeparationGuard:
    """A thread that trips ``signal`` when two drones come closer than ``min_m`` (m)."""

    plans: dict[str, Any]
    """Each drone's plan by name, in the fleet file's order; its ``to_world`` (3,) m is added to
    its estimate."""
    signal: FleetSignal
    min_m: float
    contexts: dict[str, Any] = field(default_factory=dict)
    """Each flying drone's flight context (its ``streams`` and ``session``)."""
    closest_m: float = math.inf
    """The least distance between two drones' estimates seen while one was airborne, m."""
    closest_pair: tuple[str, str] = ("", "")
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def register(self, name: str, ctx: Any) -> None:
        with self._lock:
            self.contexts[name] = ctx

    def positions(self) -> dict[str, tuple[np.ndarray, bool]]:
        """Each flying drone's latest estimate in the world frame (m) and whether airborne."""
        with self._lock:
            # in the fleet file's order, so a pair is named as the file lists it
            items = [(n, self.contexts[n]) for n in self.plans if n in self.contexts]
        out = {}
        for name, ctx in items:
            s = ctx.streams.latest()
            if s is not None and np.all(np.isfinite(s.pos)):
                out[name] = (s.pos + self.plans[name].to_world, ctx.session.airborne)
        return out

    def check_once(self) -> None:
        pos = self.positions()
        for (a, (pa, fa)), (b, (pb, fb)) in itertools.combinations(pos.items(), 2):
            if not (fa or fb):
                continue  # two drones standing on the floor are where the operator put them
            d = float(np.linalg.norm(pa - pb))
            if d < self.closest_m:
                self.closest_m, self.closest_pair = d, (a, b)
            if self.min_m > 0 and d < self.min_m:
                self.signal.trip(f"{a} and {b} came {d:.3f} m apart, closer than the minimum "
                                 f"separation of {self.min_m:.3g} m", kind=SeparationAbort)

    def _run(self) -> None:
        while not self._stop.wait(GUARD_PERIOD_S):
            self.check_once()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="cfrl-fleet-guard", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
