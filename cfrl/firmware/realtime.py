"""Runs a :class:`~cfrl.firmware.firmware.Firmware` at 1 kHz against the wall clock.

A thread wakes about every 2 ms, or at once when a link posts a packet, works the firmware's
packet queue and runs the ticks that are due since the loop started, so onboard time follows
wall time and never runs ahead of it.  When the host was busy it catches up, two ticks at a
time (releasing the firmware lock and the interpreter in between).  Links never wait on this
thread (:meth:`Firmware.post <cfrl.firmware.firmware.Firmware.post>`), so a slow tick holds up
only the simulated drone, never the link.

Degrading honestly when the host is starved of CPU, the loop counts:

- :attr:`RealtimeLoop.late_ms`: ticks (onboard milliseconds) that ran more than
  :data:`LATE_TOLERANCE_MS` after their wall-clock time; :attr:`RealtimeLoop.late_ms_max`, the
  furthest behind the clock has been;
- :attr:`RealtimeLoop.skipped_ms`: onboard time never simulated.  A stall longer than
  ``max_lag_s`` (a tick that overran, a host that froze the process) is not caught up: the
  clock jumps, as a firmware that had been frozen resumes, and the missed time is counted.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from cfrl.firmware.firmware import Firmware

CHUNK_TICKS = 2
LATE_TOLERANCE_MS = 10
"""A tick this much behind its wall-clock time counts as late (the loop wakes every 2 ms and
a host's scheduler may add a few ms without the drone noticing at its 100 Hz control rates)."""


@dataclass(frozen=True)
class Lateness:
    """How far the simulated drone's clock fell behind wall time, ms (see the module)."""

    late_ms: int
    late_ms_max: int
    skipped_ms: int
    errors: int

    def as_dict(self) -> dict[str, int]:
        return {"late_ms": self.late_ms, "late_ms_max": self.late_ms_max,
                "skipped_ms": self.skipped_ms, "errors": self.errors}

    def __add__(self, other: Lateness) -> Lateness:
        return Lateness(self.late_ms + other.late_ms, max(self.late_ms_max, other.late_ms_max),
                        self.skipped_ms + other.skipped_ms, self.errors + other.errors)

    @property
    def degraded(self) -> bool:
        """Whether any tick ran late or was skipped."""
        return self.late_ms > 0 or self.skipped_ms > 0


NO_LATENESS = Lateness(0, 0, 0, 0)


class RealtimeLoop(threading.Thread):
    """The firmware's clock: ``start()`` it, ``stop()`` it."""

    def __init__(self, firmware: Firmware, wake_s: float = 0.002, max_lag_s: float = 1.0) -> None:
        super().__init__(name="cfrl-sim-firmware", daemon=True)
        self.firmware = firmware
        self.wake_s = wake_s
        self.max_lag_ms = int(max_lag_s * 1000)
        self.skipped_ms = 0
        self.late_ms = 0
        self.late_ms_max = 0
        self._stop_event = threading.Event()
        self._wake = threading.Event()
        firmware.wake = self._wake.set

    def lateness(self) -> Lateness:
        return Lateness(self.late_ms, self.late_ms_max, self.skipped_ms,
                        self.firmware.error_count)

    def stop(self, timeout: float = 1.0) -> bool:
        """Stop the loop and wait up to ``timeout`` s for the thread (unless called from it);
        False when it is still running (a tick that does not end)."""
        self._stop_event.set()
        self._wake.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout)
        return not self.is_alive()

    def run(self) -> None:
        fw = self.firmware
        t0 = time.monotonic() - fw.now_ms / 1000.0
        while not self._stop_event.is_set():
            self._wake.clear()
            due = int((time.monotonic() - t0) * 1000.0)
            behind = due - fw.now_ms
            if behind > self.max_lag_ms:
                self.skipped_ms += behind
                t0 += behind / 1000.0
                fw.record_error(f"tick {fw.now_ms}: {behind} ms behind the wall clock, skipped")
                behind = 0
            self.late_ms_max = max(self.late_ms_max, behind)
            first = True
            while (behind > 0 or first) and not self._stop_event.is_set():
                n = min(behind, CHUNK_TICKS)
                # ticks this far behind their wall time count as late
                self.late_ms += max(0, min(n, behind - LATE_TOLERANCE_MS))
                first = False
                try:
                    fw.advance(n)
                except Exception as exc:
                    # a bug must not freeze the drone silently: record it, skip the tick
                    fw.record_error(f"tick {fw.now_ms}: {type(exc).__name__}: {exc}")
                    fw.now_ms += 1
                    break  # the clock is read again before any further tick
                behind -= n
                if behind > 0:
                    # catching up: hand the interpreter to the link threads between chunks,
                    # rather than at the interpreter's 5 ms switch interval
                    time.sleep(0)
            next_tick = t0 + (fw.now_ms + self.wake_s * 1000.0) / 1000.0
            delay = next_tick - time.monotonic()
            if delay > 0:
                self._wake.wait(delay)
