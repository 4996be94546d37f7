"""The simulated Crazyflie board: power, the radio chip's own packets, and the firmware clock.

On a real Crazyflie the nRF51 radio chip answers a few packets itself and switches the STM32
(which runs the firmware) on and off.  :class:`SimCrazyflie` does the same around
:class:`~cfrl.firmware.firmware.Firmware`:

- the scan probe (a bare ``0xFF`` header, port 15 channel 3) is answered with ``0xFF``;
- ``0xFF 0xFE cmd …`` are cflib's ``PowerSwitch`` commands: 0x01 all off, 0x02 STM32 off,
  0x03 STM32 on (a fresh boot: parameters back to their defaults plus the EEPROM), 0xFF/0xF0
  reset (``reboot_to_fw``: the same fresh boot).  Each is echoed, as cflib waits for a reply;
- everything else goes to the firmware while it is powered, and is dropped while it is off.

A fresh boot is the only way out of the supervisor's locked state (after an emergency stop or
a watchdog timeout in flight), as on a real drone.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions
from cfrl.firmware.realtime import RealtimeLoop

NRF_HEADER = 0xFF
CMD_ALL_OFF = 0x01
CMD_SYS_OFF = 0x02
CMD_SYS_ON = 0x03
CMD_RESET_INIT = 0xFF
CMD_RESET = 0xF0

Emit = Callable[[bytes, Any], None]


class SimCrazyflie:
    """A simulated drone that can be powered on, off and rebooted; thread-safe."""

    def __init__(self, options: SimOptions, emit: Emit) -> None:
        self.options = options.validated()
        self._emit = emit
        self._lock = threading.Lock()
        self.firmware: Firmware | None = None
        self._loop: RealtimeLoop | None = None
        self.boots = 0

    def power_on(self) -> Firmware:
        """Boot a fresh firmware and start its clock (no-op when already on)."""
        with self._lock:
            if self.firmware is None:
                self.firmware = Firmware(self.options, self._emit)
                self._loop = RealtimeLoop(self.firmware)
                self._loop.start()
                self.boots += 1
            return self.firmware

    def power_off(self) -> None:
        """Stop the clock and drop the firmware (its RAM state is lost, the EEPROM kept)."""
        with self._lock:
            loop, fw = self._loop, self.firmware
            self._loop = self.firmware = None
        if loop is not None:
            loop.stop()
        if fw is not None:
            fw.close()

    def reboot(self) -> Firmware:
        self.power_off()
        return self.power_on()

    @property
    def loop(self) -> RealtimeLoop | None:
        return self._loop

    def receive(self, raw: bytes, client: Any = None) -> None:
        """One raw packet from ``client``."""
        if not raw:
            return
        if raw[0] == NRF_HEADER:
            self._nrf(raw, client)
            return
        fw = self.firmware
        if fw is not None:
            fw.receive(raw, client)

    def _nrf(self, raw: bytes, client: Any) -> None:
        if len(raw) == 1:
            self._emit(bytes((NRF_HEADER,)), client)
            return
        if len(raw) < 3 or raw[1] != 0xFE:
            return
        cmd = raw[2]
        self._emit(raw, client)
        if cmd in (CMD_ALL_OFF, CMD_SYS_OFF):
            self.power_off()
        elif cmd == CMD_SYS_ON:
            self.power_on()
        elif cmd == CMD_RESET and raw[3:4] == b"\x01":
            self.reboot()
