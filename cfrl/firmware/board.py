"""The simulated Crazyflie board: power, the radio chip's own packets, and the firmware clock.

On a real Crazyflie the nRF51 radio chip answers a few packets itself and switches the STM32
(which runs the firmware) on and off.  :class:`SimCrazyflie` does the same around
:class:`~cfrl.firmware.firmware.Firmware`:

- the scan probe (a bare ``0xFF`` header, port 15 channel 3) is answered with ``0xFF``;
- ``0xFF 0xFE cmd …`` are cflib's ``PowerSwitch`` commands: 0x01 all off, 0x02 STM32 off,
  0x03 STM32 on (a fresh boot: parameters back to their defaults plus the EEPROM), 0xFF/0xF0
  reset (``reboot_to_fw``: the same fresh boot).  Each is echoed at once on the receiving
  thread (through ``emit_now`` when given), as cflib's ``PowerSwitch`` waits only 0.1 s for
  the reply; the power change itself runs on the board's own thread, in order;
- everything else goes to the firmware while it is powered (:meth:`Firmware.post`, which
  never waits on a tick), is held while it boots (the STM32 is coming up; cflib's UDP driver
  never resends, so a request sent right after a power-on must not be lost) and is dropped
  while it is off.

A fresh boot is the only way out of the supervisor's locked state (after an emergency stop or
a watchdog timeout in flight), as on a real drone.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import threading
from collections.abc import Callable
from typing import Any

from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions
from cfrl.firmware.realtime import NO_LATENESS, Lateness, RealtimeLoop
from cfrl.firmware.shared_clock import ClockedFirmware, SharedClock
from cfrl.sim.world import Member, World
from cfrl.sim.world import world as shared_world

NRF_HEADER = 0xFF
CMD_ALL_OFF = 0x01
CMD_SYS_OFF = 0x02
CMD_SYS_ON = 0x03
CMD_RESET_INIT = 0xFF
CMD_RESET = 0xF0
LATENESS_LOG_ENV = "CFRL_SIM_LATENESS_LOG"
"""When set, each powered-off firmware appends its lateness as one JSON line to this file (how
``bench/suite_under_load.sh`` sees the late ms of every simulated drone in a test run)."""
HELD_MAX = 256
"""Packets held for a booting STM32 at most."""

Emit = Callable[[bytes, Any], None]


def _append_lateness(record: dict[str, int]) -> None:
    path = os.environ.get(LATENESS_LOG_ENV)
    if not path:
        return
    try:
        with open(path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")  # one short line: appends do not interleave
    except OSError:
        pass  # a benchmark aid: never a reason for the drone to fail


class SimCrazyflie:
    """A simulated drone that can be powered on, off and rebooted; thread-safe."""

    def __init__(self, options: SimOptions, emit: Emit, emit_now: Emit | None = None,
                 name: str = "", world: World | None = None, clock: SharedClock | None = None) -> None:
        self.options = options
        self.clock = clock
        """The clock thread this drone's firmware ticks on, shared with other drones
        (:mod:`cfrl.firmware.shared_clock`); None: a thread of its own (``RealtimeLoop``)."""
        self.name = name
        """What the drone is called in its shared world (a URI); set before :meth:`power_on`."""
        self.world = world if world is not None else \
            (shared_world(options.world) if options.world else None)
        """The shared world (:mod:`cfrl.sim.world`) its firmware reports to: ``world`` when
        given, else the one ``options.world`` names, else None."""
        self._member: Member | None = None
        self._emit = emit
        self._emit_now = emit_now or emit
        self._lock = threading.Lock()
        self.firmware: Firmware | None = None
        self._loop: RealtimeLoop | ClockedFirmware | None = None
        self._loop_started = False
        self.boots = 0
        self._past = NO_LATENESS
        """Lateness of the firmwares powered off since the board was made."""
        self._past_errors: list[str] = []
        self._booting = False
        self._held: collections.deque[tuple[bytes, Any]] = collections.deque(maxlen=HELD_MAX)
        self._jobs: queue.Queue[Callable[[], object]] | None = None
        self._closed = False

    def power_on(self, clock: bool = True) -> Firmware:
        """Boot a fresh firmware and start its clock (no-op when already on).  ``clock``
        False leaves the clock for :meth:`start_clock` (a fleet boots every drone first, so
        that no drone's clock runs while the others boot, and then starts them together)."""
        with self._lock:
            self._booting = True
        fw: Firmware | None = None
        try:
            with self._lock:
                fw = self.firmware
            if fw is None:
                if self.world is not None and self._member is None:
                    # one member for the board's whole life: its lateness spans every boot
                    self._member = self.world.join(self.name or "sim", lateness=self.lateness)
                fw = Firmware(self.options, self._emit, world_member=self._member)
                loop = self.clock.member(fw) if self.clock is not None else RealtimeLoop(fw)
                self._loop_started = clock
                if clock:
                    loop.start()
                with self._lock:
                    self.firmware, self._loop = fw, loop
                    self.boots += 1
            return fw
        finally:
            with self._lock:
                # what arrived while booting goes first, in order
                for raw, client in self._held if fw is not None else ():
                    fw.post(raw, client)
                self._held.clear()
                self._booting = False

    def start_clock(self) -> None:
        """Start the clock of a firmware powered on with ``clock=False`` (no-op otherwise)."""
        with self._lock:
            loop, started = self._loop, self._loop_started
            self._loop_started = True
        if loop is not None and not started:
            loop.start()

    def power_off(self) -> None:
        """Stop the clock and drop the firmware (its RAM state is lost, the EEPROM kept).

        Returns within about 2 s whatever the firmware is doing: a tick that does not end is
        left to the process's exit (and recorded)."""
        with self._lock:
            loop, fw = self._loop, self.firmware
            self._loop = self.firmware = None
        if loop is not None:
            loop.stop(timeout=0.8)
            self._past = self._past + loop.lateness()
            _append_lateness(loop.lateness().as_dict())
        if fw is not None:
            self._past_errors = (self._past_errors + fw.errors)[-20:]
            fw.close(timeout=0.3)

    def close(self) -> None:
        """Power off for good: pending power-switch commands are dropped."""
        self._closed = True
        if self._jobs is not None:
            self._jobs.put(lambda: None)
        self.power_off()

    def reboot(self) -> Firmware:
        self.power_off()
        return self.power_on()

    @property
    def loop(self) -> RealtimeLoop | ClockedFirmware | None:
        return self._loop

    def lateness(self) -> Lateness:
        """Late and skipped ms (and firmware errors) over every boot so far."""
        loop = self._loop
        return self._past + loop.lateness() if loop is not None else self._past

    def errors(self) -> list[str]:
        """The last unexpected firmware errors over every boot so far."""
        fw = self.firmware
        return (self._past_errors + (list(fw.errors) if fw is not None else []))[-20:]

    def receive(self, raw: bytes, client: Any = None) -> None:
        """One raw packet from ``client``; never waits on the firmware's tick."""
        if not raw:
            return
        if raw[0] == NRF_HEADER:
            self._nrf(raw, client)
            return
        with self._lock:
            if self._booting:
                self._held.append((raw, client))
                return
            fw = self.firmware
        if fw is not None:
            fw.post(raw, client)

    def _nrf(self, raw: bytes, client: Any) -> None:
        if len(raw) == 1:
            self._emit_now(bytes((NRF_HEADER,)), client)
            return
        if len(raw) < 3 or raw[1] != 0xFE:
            return
        cmd = raw[2]
        self._emit_now(raw, client)
        if cmd in (CMD_ALL_OFF, CMD_SYS_OFF):
            self._later(self.power_off)
        elif cmd == CMD_SYS_ON:
            self._later_boot()
        elif cmd == CMD_RESET and raw[3:4] == b"\x01":
            self._later(self.power_off)
            self._later_boot()

    def _later_boot(self) -> None:
        # packets sent after the power-on command wait for the boot instead of being lost
        with self._lock:
            self._booting = True
        self._later(self.power_on)

    def _later(self, job: Callable[[], object]) -> None:
        """Run a power change on the board's thread, after the earlier ones."""
        with self._lock:
            if self._jobs is None:
                self._jobs = queue.Queue()
                threading.Thread(target=self._work, name="cfrl-sim-power", daemon=True).start()
            self._jobs.put(job)

    def _work(self) -> None:
        jobs = self._jobs
        assert jobs is not None
        while not self._closed:
            job = jobs.get()
            if self._closed:
                return
            job()
