"""One 1 kHz clock thread for several simulated Crazyflies of one process (a served fleet).

:class:`~cfrl.firmware.realtime.RealtimeLoop` gives each drone its own thread, which wakes every
2 ms.  With N drones in one interpreter that is N threads contending for its lock and N timed
wake-ups every 2 ms, each a system call (a cost that grows with N beside the ticks themselves,
and is large on a sandboxed host).  :class:`SharedClock` runs every drone's due ticks from one
thread instead: on each wake it goes round the drones, two ticks (``CHUNK_TICKS``) each per
turn, until every one has caught up with the wall clock, then sleeps until the earliest next
tick (or until a link posts a packet).  Each drone keeps its own onboard clock and its own
count of late and skipped milliseconds, by the same rules as ``RealtimeLoop`` (a tick more than
``LATE_TOLERANCE_MS`` behind is late; a stall beyond ``max_lag_s`` is skipped and counted).

A drone's :class:`ClockedFirmware` has the loop's interface that
:class:`~cfrl.firmware.board.SimCrazyflie` uses (``start``, ``stop``, ``lateness``,
``is_alive``), so a drone can be powered off and on (a new firmware joins) while the others fly.
"""

from __future__ import annotations

import threading
import time

from cfrl.firmware.firmware import Firmware
from cfrl.firmware.realtime import CHUNK_TICKS, LATE_TOLERANCE_MS, Lateness


class ClockedFirmware:
    """One drone's place on a :class:`SharedClock` (the interface of a ``RealtimeLoop``)."""

    def __init__(self, clock: SharedClock, firmware: Firmware, max_lag_s: float) -> None:
        self.clock = clock
        self.firmware = firmware
        self.max_lag_ms = int(max_lag_s * 1000)
        self.skipped_ms = 0
        self.late_ms = 0
        self.late_ms_max = 0
        self.t0 = 0.0
        """Wall-clock (monotonic) s of the firmware's onboard 0."""
        self.running = False
        self._stopped = False
        firmware.wake = clock.wake

    def lateness(self) -> Lateness:
        return Lateness(self.late_ms, self.late_ms_max, self.skipped_ms, self.firmware.error_count)

    def start(self) -> None:
        """The firmware's clock runs from now (no-op once started or stopped)."""
        if self.running or self._stopped:
            return
        self.t0 = time.monotonic() - self.firmware.now_ms / 1000.0
        self.running = True
        self.clock.add(self)

    def is_alive(self) -> bool:
        return self.running

    def stop(self, timeout: float = 1.0) -> bool:
        """No tick of this firmware after this returns (False when its running tick did not end
        within ``timeout`` s)."""
        self._stopped = True
        self.running = False
        self.clock.remove(self)
        fw = self.firmware
        if threading.current_thread() is self.clock.thread:
            return True
        if not fw.lock.acquire(timeout=timeout):
            return False
        fw.lock.release()  # a tick in progress has ended; the next turn sees _stopped
        return True

    def due_in_s(self, now: float) -> float:
        """Seconds until the next tick is due (negative: behind)."""
        return self.t0 + (self.firmware.now_ms + 1) / 1000.0 - now

    def turn(self, first: bool) -> bool:
        """Run up to ``CHUNK_TICKS`` of the due ticks (on the first turn of a wake at least the
        queued packets); whether ticks are still due."""
        fw = self.firmware
        with fw.lock:
            if self._stopped:
                return False
            due = int((time.monotonic() - self.t0) * 1000.0)
            behind = due - fw.now_ms
            if behind > self.max_lag_ms:
                self.skipped_ms += behind
                self.t0 += behind / 1000.0
                fw.record_error(f"tick {fw.now_ms}: {behind} ms behind the wall clock, skipped")
                behind = 0
            self.late_ms_max = max(self.late_ms_max, behind)
            if behind <= 0 and not first:
                return False
            n = max(0, min(behind, CHUNK_TICKS))
            self.late_ms += max(0, min(n, behind - LATE_TOLERANCE_MS))
            try:
                fw.advance(n)
            except Exception as exc:
                # a bug must not freeze the drone silently: record it, skip the tick
                fw.record_error(f"tick {fw.now_ms}: {type(exc).__name__}: {exc}")
                fw.now_ms += 1
                return False
            return behind - n > 0


class SharedClock:
    """The clock thread of several firmwares (see the module); ``close()`` ends it."""

    def __init__(self, wake_s: float = 0.002, max_lag_s: float = 1.0) -> None:
        self.wake_s = wake_s
        self.max_lag_s = max_lag_s
        self._members: tuple[ClockedFirmware, ...] = ()
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None

    def member(self, firmware: Firmware) -> ClockedFirmware:
        """A clock for ``firmware`` (it runs once ``start()`` is called on it)."""
        return ClockedFirmware(self, firmware, self.max_lag_s)

    def wake(self) -> None:
        """A link posted a packet: work the queues now."""
        self._wake.set()

    def add(self, m: ClockedFirmware) -> None:
        with self._lock:
            self._members = (*self._members, m)
            if self.thread is None:
                self.thread = threading.Thread(target=self._run, name="cfrl-sim-fleet-clock",
                                               daemon=True)
                self.thread.start()
        self._wake.set()

    def remove(self, m: ClockedFirmware) -> None:
        with self._lock:
            self._members = tuple(x for x in self._members if x is not m)

    def close(self, timeout: float = 1.0) -> None:
        """Stop the thread (the firmwares' ticks stop with it)."""
        self._stop.set()
        self._wake.set()
        t = self.thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.clear()
            members = self._members
            first = True
            busy = True
            while busy and not self._stop.is_set():
                busy = False
                for m in members:
                    busy = m.turn(first) or busy
                first = False
                if busy:
                    # catching up: hand the interpreter to the link threads between rounds
                    time.sleep(0)
                members = self._members
            now = time.monotonic()
            delay = min((m.due_in_s(now) for m in self._members), default=0.2) + self.wake_s - 0.001
            if delay > 0:
                self._wake.wait(delay)


__all__ = ["ClockedFirmware", "SharedClock"]
