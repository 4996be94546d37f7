"""CRTP packets as the simulated firmware sees them: one header byte, up to 30 data bytes.

Header = ``port << 4 | channel``; the two reserved bits (0x0C) that cflib sets are ignored.
Only the link layer (:mod:`cfrl.link`) turns these into cflib objects; the firmware works on
plain bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_DATA = 30
"""Largest CRTP payload, bytes (``CRTP_MAX_DATA_SIZE``)."""

PORT_CONSOLE = 0x0
PORT_PARAM = 0x2
PORT_COMMANDER = 0x3
PORT_MEM = 0x4
PORT_LOG = 0x5
PORT_LOCALIZATION = 0x6
PORT_SETPOINT_GENERIC = 0x7
PORT_SETPOINT_HL = 0x8
PORT_SUPERVISOR = 0x9
PORT_PLATFORM = 0xD
PORT_LINK = 0xF


@dataclass(frozen=True)
class Packet:
    """One CRTP packet: ``port`` 0–15, ``channel`` 0–3, ``data`` 0–30 bytes."""

    port: int
    channel: int
    data: bytes = b""

    @classmethod
    def parse(cls, raw: bytes) -> Packet | None:
        """The packet in a raw datagram, or None when it is empty or longer than CRTP allows."""
        if not raw or len(raw) > MAX_DATA + 1:
            return None
        header = raw[0]
        return cls(port=(header >> 4) & 0x0F, channel=header & 0x03, data=bytes(raw[1:]))

    def to_bytes(self) -> bytes:
        """Header byte followed by the payload."""
        return bytes(((self.port & 0x0F) << 4 | (self.channel & 0x03),)) + self.data[:MAX_DATA]


def reply(request: Packet, data: bytes) -> Packet:
    """A packet on the request's port and channel carrying ``data``."""
    return Packet(request.port, request.channel, data)
