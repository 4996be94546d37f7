"""Runs a :class:`~cfrl.firmware.firmware.Firmware` at 1 kHz against the wall clock.

A thread wakes about every 2 ms and runs the ticks that are due since the loop started, so
onboard time follows wall time: when the host was busy it catches up (two ticks at a time,
releasing the firmware lock and the interpreter in between so links are served at once), and
it never runs ahead of the clock.  After
a stall longer than ``max_lag_s`` the missed time is skipped instead (counted in
:attr:`RealtimeLoop.skipped_ms`), as a firmware that had been frozen would resume.
"""

from __future__ import annotations

import threading
import time

from cfrl.firmware.firmware import Firmware

CHUNK_TICKS = 2


class RealtimeLoop(threading.Thread):
    """The firmware's clock: ``start()`` it, ``stop()`` it."""

    def __init__(self, firmware: Firmware, wake_s: float = 0.002, max_lag_s: float = 1.0) -> None:
        super().__init__(name="cfrl-sim-firmware", daemon=True)
        self.firmware = firmware
        self.wake_s = wake_s
        self.max_lag_ms = int(max_lag_s * 1000)
        self.skipped_ms = 0
        self.late_ms_max = 0
        self._stop_event = threading.Event()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the loop and wait for the thread (unless called from it)."""
        self._stop_event.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout)

    def run(self) -> None:
        fw = self.firmware
        t0 = time.monotonic() - fw.now_ms / 1000.0
        while not self._stop_event.is_set():
            due = int((time.monotonic() - t0) * 1000.0)
            behind = due - fw.now_ms
            if behind > self.max_lag_ms:
                self.skipped_ms += behind
                t0 += behind / 1000.0
                behind = 0
            self.late_ms_max = max(self.late_ms_max, behind)
            while behind > 0 and not self._stop_event.is_set():
                n = min(behind, CHUNK_TICKS)
                try:
                    fw.advance(n)
                except Exception as exc:
                    # a bug must not freeze the drone silently: record it, skip the tick
                    fw.errors.append(f"tick {fw.now_ms}: {type(exc).__name__}: {exc}")
                    del fw.errors[:-20]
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
                self._stop_event.wait(delay)
