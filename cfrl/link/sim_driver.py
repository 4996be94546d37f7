"""The cflib link driver for ``sim://``: a simulated Crazyflie inside the calling process.

``connect`` powers on a fresh :class:`~cfrl.firmware.board.SimCrazyflie` (parameters from
the EEPROM file) and starts its 1 kHz clock; ``close`` powers it off.  Packets go straight to
the firmware and replies come back through a queue, with the URI's faults applied on the way
(:mod:`cfrl.link.faults`).  Like cflib's UDP driver it needs no resending
(``needs_resending`` is False): nothing is lost that cflib waits for.
"""

from __future__ import annotations

import queue
import time
from typing import Any

from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket
from cflib.crtp.exceptions import WrongUriType

from cfrl.firmware.board import SimCrazyflie
from cfrl.firmware.options import parse_uri
from cfrl.link.faults import DOWN, DROP_REPORT_S, UP, DelayLine, FaultyPipe, LinkFaults

PREFIX = "sim://"


class SimDriver(CRTPDriver):
    """``sim://[?options]`` (see :mod:`cfrl.firmware.options`)."""

    def __init__(self) -> None:
        super().__init__()
        self.needs_resending = False
        self.uri = ""
        self.board: SimCrazyflie | None = None
        self._in: queue.Queue[bytes] = queue.Queue()
        self._faults: LinkFaults | None = None
        self._delay: DelayLine | None = None
        self._up: FaultyPipe | None = None
        self._link_error_callback: Any = None
        self._reported = False

    def connect(self, uri: str, radio_link_statistics_callback: Any,
                link_error_callback: Any) -> None:
        if not uri.startswith(PREFIX):
            raise WrongUriType("Not a sim URI")
        if self.board is not None:
            raise Exception("Link already open!")
        opts = parse_uri(uri, check_files=False)  # checked by cfrl before a driver loads
        self.uri = uri
        self._link_error_callback = link_error_callback
        self._faults = LinkFaults(opts.loss, opts.latency_ms, opts.drop_after_s, opts.seed)
        self._delay = DelayLine() if opts.latency_ms > 0 else None
        down = FaultyPipe(self._faults, DOWN, self._in.put, self._delay)
        self.board = SimCrazyflie(opts, emit=lambda raw, client: down.send(raw), name=uri)
        self.board.power_on()
        board = self.board
        self._up = FaultyPipe(self._faults, UP, lambda raw: board.receive(raw, self), self._delay)

    def send_packet(self, pk: CRTPPacket) -> None:
        if self._up is None:
            return
        self._up.send(bytes((pk.header,)) + bytes(pk.data))

    def receive_packet(self, wait: float = 0) -> CRTPPacket | None:
        deadline = None if wait < 0 else time.monotonic() + wait
        while True:
            self._check_drop()
            remaining = 0.1 if deadline is None else deadline - time.monotonic()
            try:
                if remaining <= 0:
                    raw = self._in.get_nowait()
                else:
                    raw = self._in.get(timeout=min(remaining, 0.1))
            except queue.Empty:
                if deadline is not None and time.monotonic() >= deadline:
                    return None
                if self.board is None:
                    return None
                continue
            return CRTPPacket(raw[0], raw[1:])

    def _check_drop(self) -> None:
        f = self._faults
        if f is None or self._reported or f.silent_for() < DROP_REPORT_S:
            return
        self._reported = True
        callback = self._link_error_callback
        if callback is not None:
            callback("Too many packets lost!")

    def close(self) -> None:
        board, self.board = self.board, None
        self._up = None
        if board is not None:
            board.power_off()
        if self._delay is not None:
            self._delay.stop()
            self._delay = None
        self._link_error_callback = None

    def lateness(self) -> dict[str, int] | None:
        """How the simulated drone kept real time so far (late/skipped ms, firmware errors)."""
        board = self.board
        return board.lateness().as_dict() if board is not None else None

    def setpoint_journal(self, timeout_s: float = 1.0) -> list[tuple[int, tuple[float, ...]]] | None:
        """The powered-on firmware's (tick ms, position m) of each streamed setpoint it
        accepted (:attr:`Firmware.setpoint_journal`); None when it is off or its lock stays
        held for ``timeout_s`` (a tick that does not end)."""
        return self._journal("setpoint_journal", timeout_s)

    def hl_journal(self, timeout_s: float = 1.0) -> list[tuple[int, int, int]] | None:
        """The powered-on firmware's (tick ms, command, errno) of each high-level command it
        ran (:attr:`Firmware.hl_journal`); None as :meth:`setpoint_journal`."""
        return self._journal("hl_journal", timeout_s)

    def _journal(self, name: str, timeout_s: float) -> list | None:
        board = self.board
        fw = board.firmware if board is not None else None
        if fw is None or not fw.lock.acquire(timeout=timeout_s):
            return None
        try:
            return list(getattr(fw, name))
        finally:
            fw.lock.release()

    def get_status(self) -> str:
        return "simulated Crazyflie (cfrl)"

    def get_name(self) -> str:
        return "sim"

    def scan_interface(self, address: Any = None) -> list[list[str]]:
        return [[PREFIX, "simulated Crazyflie (cfrl)"]]

    def enum(self) -> list[list[str]]:
        return [[PREFIX, "simulated Crazyflie (cfrl)"]]

    def get_help(self) -> str:
        return "sim://[?deck=flow|lighthouse|none&loss=&latency_ms=&drop_after_s=&vbat=&seed=" \
               "&backend=numpy|pybullet&eeprom=PATH&wind=fx,fy,fz&start=x,y&world=NAME]"
