"""Safety rules checked on every tick of a flight: link alive, inside the geofence, not
tilted past the limit, no operator interrupt.

:meth:`SafetyMonitor.check` raises the exception that says what happened; the flight
session decides the response from its type (land for a geofence or an interrupt, motors off
for a tilt, nothing to send for a lost link: the firmware's watchdog brings the drone down).

:class:`InterruptGuard` turns the first Ctrl-C (SIGINT, or SIGTERM) into a request the
flight loop sees at its next tick, so the drone lands instead of the program dying in the
air; a second Ctrl-C during the landing stops the motors at once.
"""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass
from types import FrameType, TracebackType

import numpy as np

from cfrl.config import FlightLimits
from cfrl.errors import LinkError, SafetyAbort
from cfrl.flight.connection import Drone
from cfrl.flight.streams import DroneStreams


class GeofenceAbort(SafetyAbort):
    """The drone left the geofence box: land."""


class TiltAbort(SafetyAbort):
    """Roll or pitch beyond the limit: stop the motors."""


class OperatorInterrupt(SafetyAbort):
    """Ctrl-C (or SIGTERM) during a flight: land, then stop."""


class InterruptGuard:
    """Context manager: SIGINT/SIGTERM set :attr:`requested` instead of raising; a second
    signal raises ``KeyboardInterrupt``.  Outside the main thread signals cannot be caught,
    so it does nothing there."""

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.signal_name = ""
        self._old: dict[int, object] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.requested.is_set():
            raise KeyboardInterrupt
        self.signal_name = signal.Signals(signum).name
        self.requested.set()

    def __enter__(self) -> InterruptGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def exception(self) -> BaseException:
        """What a flight loop raises once :attr:`requested` is set: an :class:`OperatorInterrupt`
        (a subclass that shares one request between several flights says its own reason)."""
        return OperatorInterrupt(f"interrupted by the operator ({self.signal_name or 'SIGINT'})")

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        self._old.clear()


@dataclass
class SafetyMonitor:
    """Checks the limits against the latest telemetry."""

    drone: Drone
    streams: DroneStreams
    limits: FlightLimits
    interrupt: InterruptGuard | None = None

    def check_link(self) -> None:
        """Raise :class:`LinkError` when cflib lost the link or telemetry went quiet."""
        self.drone.check_link()
        age = self.streams.age_s()
        if age > self.limits.link_timeout_s:
            raise LinkError(f"link to {self.drone.uri} lost: no telemetry for {age:.2f} s "
                            f"(limit {self.limits.link_timeout_s:g} s); the drone's setpoint "
                            "watchdog will level it out and stop the motors")

    def check_tilt(self) -> None:
        """Raise :class:`TiltAbort` when roll or pitch is beyond the limit."""
        s = self.streams.latest()
        if s is None:
            return
        tilt = float(np.max(np.abs(s.rpy[:2])))
        if tilt > self.limits.max_tilt_rad:
            raise TiltAbort(f"tilt {np.degrees(tilt):.0f}° exceeds the {self.limits.max_tilt_deg:g}° "
                            "limit")

    def check_geofence(self) -> None:
        """Raise :class:`GeofenceAbort` when the position estimate is outside the box."""
        s = self.streams.latest()
        if s is None:
            return
        lo, hi = np.asarray(self.limits.geofence_min), np.asarray(self.limits.geofence_max)
        out = (s.pos < lo) | (s.pos > hi)
        if np.any(out):
            axes = ", ".join(f"{'xyz'[i]} = {s.pos[i]:+.2f} m" for i in np.flatnonzero(out))
            box = " .. ".join("(" + ", ".join(f"{v:g}" for v in c) + ")" for c in (lo, hi))
            raise GeofenceAbort(f"left the geofence ({axes}; box {box} m)")

    def check(self, airborne: bool = True) -> None:
        """All rules (tilt and geofence only while airborne); raise the first that is broken."""
        if self.interrupt is not None and self.interrupt.requested.is_set():
            raise self.interrupt.exception()
        self.check_link()
        if airborne:
            self.check_tilt()
            self.check_geofence()
