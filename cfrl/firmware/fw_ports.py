"""The simulated firmware's small CRTP ports: link, platform, supervisor, localization and the
setpoint ports' decoding, each packet to its handler (parameters, logs, memories and the
high-level commander have their own services).

Mixed into :class:`cfrl.firmware.firmware.Firmware`; a NaN or infinite streamed setpoint is
dropped at decode and counted (``setpoints_refused``), the setpoint in force stays.
"""

from __future__ import annotations

import logging
import math
import struct
from typing import Any

import numpy as np

from cfrl.firmware import crtp
from cfrl.firmware.cfassert import FirmwareAssert
from cfrl.firmware.commander import PRIORITY_CRTP, FwSetpoint, NonFiniteSetpoint, decode_generic
from cfrl.firmware.crtp import Packet, reply
from cfrl.firmware.version import FIRMWARE_RELEASE

PROTOCOL_VERSION = 12
FIRMWARE_VERSION = FIRMWARE_RELEASE
DEVICE_TYPE = "Crazyflie 2.1"

INBOX_MAX = 1024
"""Packets queued for the firmware's thread at most (a flood beyond it drops the oldest)."""

log = logging.getLogger("cfrl.sim")


class CrtpPorts:
    """Packet dispatch by port (see the module notes); state lives on the firmware."""

    param_service: Any
    logs: Any
    legacy: Any
    commander: Any
    hlc: Any
    memory: Any
    supervisor: Any
    estimator: Any
    setpoint_journal: Any
    hl_journal: Any
    setpoints_refused: int
    ext_pos: Any
    ext_quat: Any
    now_ms: int
    lock: Any
    wake: Any
    halted_until_ms: int | None
    inbox_dropped: int
    rx_count: int
    last_client: Any
    last_rx_ms: int
    _inbox: Any

    def _send(self, pk: Packet, client: Any) -> None:  # the firmware's transmit
        raise NotImplementedError

    def record_error(self, text: str) -> None:  # the firmware's error journal
        raise NotImplementedError

    def _assert_fail(self, exc: Any) -> None:  # the firmware's assertFail
        raise NotImplementedError

    # -- CRTP in ---------------------------------------------------------------------------
    def receive(self, raw: bytes, client: Any = None) -> None:
        """Handle one raw packet from ``client`` now (under :attr:`lock`); replies go to
        ``client`` through ``emit``.  For single-threaded callers; links use :meth:`post`."""
        pk = Packet.parse(raw)
        if pk is None or self.halted_until_ms is not None:
            return
        with self.lock:
            self._seen(client)
            self._handle(pk, client)

    def post(self, raw: bytes, client: Any = None) -> None:
        """Take one raw packet from a link thread without waiting (see the module docstring)."""
        pk = Packet.parse(raw)
        if pk is None or self.halted_until_ms is not None:
            return  # a resetting STM32 takes nothing (the nRF51 acknowledges it on the radio)
        self._seen(client)
        answers = self._link_layer(pk)
        if answers is not None:
            for r in answers:
                self._send(r, client)
            return
        if self.lock.acquire(blocking=False):
            # no tick running: handled here and now (after what was queued before it), so a
            # starved firmware thread does not delay requests that find the firmware idle
            try:
                self._work_inbox()
                self._handle(pk, client)
            finally:
                self.lock.release()
            return
        if len(self._inbox) >= INBOX_MAX:
            self._inbox.popleft()
            self.inbox_dropped += 1
        self._inbox.append((pk, client))
        if self.wake is not None:
            self.wake()

    def _seen(self, client: Any) -> None:
        # plain assignments (atomic under the GIL): the link is up, the console goes there
        self.rx_count += 1
        self.last_client = client
        self.last_rx_ms = self.now_ms

    def _work_inbox(self) -> None:
        """Handle the queued packets (on the firmware's thread, under :attr:`lock`)."""
        inbox = self._inbox
        while inbox:
            pk, client = inbox.popleft()
            self._handle(pk, client)

    def _handle(self, pk: Packet, client: Any) -> None:
        if self.halted_until_ms is not None:
            return  # queued before the assert: the reset loses it
        try:
            replies = self._dispatch(pk, client)
        except FirmwareAssert as exc:
            self._assert_fail(exc)
            return  # a reply queued for sending is lost with the reset
        except Exception as exc:
            # a packet no handler anticipated: ignored, as the firmware would not crash on
            # it either; kept for diagnosis
            self.record_error(f"{pk.port}:{pk.channel} {pk.data.hex()}: "
                              f"{type(exc).__name__}: {exc}")
            replies = []
        for r in replies:
            self._send(r, client)

    @property
    def uptime_ms(self) -> int:  # the firmware's clock
        raise NotImplementedError

    def _yaw_deg(self) -> float:  # the firmware's estimate's yaw
        raise NotImplementedError

    def _link_layer(self, pk: Packet) -> list[Packet] | None:
        """Answers that depend on nothing the firmware's thread changes; None for the rest."""
        port, ch = pk.port, pk.channel
        if port == crtp.PORT_LINK and ch in (0, 1):
            return self._dispatch(pk, None)
        if port == crtp.PORT_PLATFORM and ch == 1:
            return self._platform(pk)
        if port == crtp.PORT_PARAM and ch == 0:
            return self.param_service.handle(pk)  # the TOC, fixed at boot
        if port == crtp.PORT_LOG and ch == 0:
            return self.logs.handle(pk, None, 0)  # the TOC, fixed at boot
        return None

    def _dispatch(self, pk: Packet, client: Any) -> list[Packet]:
        port = pk.port
        if port == crtp.PORT_PARAM:
            return self.param_service.handle(pk)
        if port == crtp.PORT_LOG:
            return self.logs.handle(pk, client, self.uptime_ms)
        try:
            if port == crtp.PORT_SETPOINT_GENERIC:
                self._generic_setpoint(pk)
                return []
            if port == crtp.PORT_COMMANDER and pk.channel == 0:
                sp = self.legacy.decode(pk.data, self.commander.priority)
                if sp is not None:
                    self._stream(sp)
                return []
        except NonFiniteSetpoint as exc:
            # dropped at decode: the setpoint in force (and its priority) stays as it was
            self.setpoints_refused += 1
            if self.setpoints_refused <= 5 or self.setpoints_refused % 1000 == 0:
                log.warning("simulated firmware: dropped %s (%d so far)", exc,
                            self.setpoints_refused)
            return []
        if port == crtp.PORT_SETPOINT_HL:
            r = self.hlc.handle(pk, self.now_ms / 1000.0)
            if r is not None:
                self.hl_journal.append((self.uptime_ms, pk.data[0], r.data[3]))
            return [r] if r is not None else []
        if port == crtp.PORT_SUPERVISOR:
            return self._supervisor_port(pk)
        if port == crtp.PORT_LOCALIZATION:
            self._localization(pk)
            return []
        if port == crtp.PORT_PLATFORM:
            return self._platform(pk)
        if port == crtp.PORT_MEM:
            return self.memory.handle(pk)
        if port == crtp.PORT_LINK:
            if pk.channel == 0:
                return [pk]
            if pk.channel == 1:
                return [reply(pk, b"Bitcraze Crazyflie".ljust(crtp.MAX_DATA, b"\0"))]
        return []

    def _stream(self, sp: FwSetpoint) -> None:
        if self.commander.set(sp, PRIORITY_CRTP, self.now_ms):
            # a streamed setpoint makes the high-level planner forget its move
            self.hlc.planner.stop()
            self.setpoint_journal.append((self.uptime_ms, tuple(sp.pos)))

    def _generic_setpoint(self, pk: Packet) -> None:
        if pk.channel == 0:
            sp = decode_generic(pk.data)
            if sp is not None:
                self._stream(sp)
        elif pk.channel == 1 and pk.data[:1] == b"\x00" and len(pk.data) == 5:
            self.hlc.tell_state(np.array(self.estimator.est.pos), np.array(self.estimator.est.vel),
                                math.radians(self._yaw_deg()))
            self.commander.relax()

    def _supervisor_port(self, pk: Packet) -> list[Packet]:
        sup = self.supervisor
        if not pk.data:
            return []
        cmd = pk.data[0]
        if pk.channel == 1:
            if cmd == 0x01 and len(pk.data) >= 2:
                ok = sup.request_arming(bool(pk.data[1]))
                return [reply(pk, bytes((0x81, int(ok), int(sup.armed))))]
            if cmd == 0x02:
                ok = sup.request_crash_recovery()
                return [reply(pk, bytes((0x82, int(ok), int(not sup.crashed))))]
            if cmd == 0x03:
                sup.emergency_stop = True
            elif cmd == 0x04:
                sup.emergency_watchdog_ms = self.now_ms
            return []
        if pk.channel == 0:
            bits = sup.info
            if cmd == 0x0C:
                return [reply(pk, bytes((0x8C,)) + struct.pack("<H", bits))]
            if 0x01 <= cmd <= 0x0B:
                return [reply(pk, bytes((0x80 | cmd, (bits >> (cmd - 1)) & 1)))]
        return []

    def _localization(self, pk: Packet) -> None:
        if pk.channel == 0 and len(pk.data) == 12:
            self.ext_pos = list(struct.unpack("<fff", pk.data))
            self.estimator.external_position(self.ext_pos)
        elif pk.channel == 1 and pk.data:
            kind = pk.data[0]
            if kind == 3:
                self.supervisor.emergency_stop = True
            elif kind == 4:
                self.supervisor.emergency_watchdog_ms = self.now_ms
            elif kind == 8 and len(pk.data) == 29:
                v = struct.unpack("<7f", pk.data[1:])
                self.ext_pos, self.ext_quat = list(v[:3]), list(v[3:])
                self.estimator.external_pose(self.ext_pos, self.ext_quat)

    def _platform(self, pk: Packet) -> list[Packet]:
        if not pk.data:
            return []
        cmd = pk.data[0]
        sup = self.supervisor
        if pk.channel == 0:
            if cmd == 0:
                return [pk]
            if cmd == 1:
                ok = sup.request_arming(bool(pk.data[1])) if len(pk.data) >= 2 else False
                return [reply(pk, bytes((1, int(ok), int(sup.armed))))]
            if cmd == 2:
                ok = sup.request_crash_recovery()
                return [reply(pk, bytes((2, int(ok), int(not sup.crashed))))]
            if cmd == 3:
                return [reply(pk, b"")]
            return [pk]
        if pk.channel == 1:
            if cmd == 0:
                return [reply(pk, struct.pack("<Bi", 0, PROTOCOL_VERSION))]
            if cmd == 1:
                return [reply(pk, b"\x01" + FIRMWARE_VERSION.encode()[: crtp.MAX_DATA - 1])]
            if cmd == 2:
                return [reply(pk, b"\x02" + DEVICE_TYPE.encode())]
        return []
