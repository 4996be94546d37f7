"""What a flight log holds, as numpy arrays and dataclasses (no ``mcap`` import).

:func:`cfrl.telemetry.reader.read_flight` builds a :class:`FlightLog`; analysis code works on
it without knowing about MCAP.  Times ``t`` are host seconds since the UNIX epoch (the MCAP
log time); ``onboard_ms`` is the drone's clock, NaN where the recorder had none.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.telemetry.schemas import METADATA_NAME


def _empty(*shape: int) -> np.ndarray:
    return np.empty((0, *shape), dtype=float)


@dataclass
class StateSeries:
    """State estimates: pos, vel (N, 3) m, m/s; rpy (N, 3) rad; quat (N, 4) x, y, z, w."""

    t: np.ndarray = field(default_factory=lambda: _empty())
    onboard_ms: np.ndarray = field(default_factory=lambda: _empty())
    pos: np.ndarray = field(default_factory=lambda: _empty(3))
    vel: np.ndarray = field(default_factory=lambda: _empty(3))
    rpy: np.ndarray = field(default_factory=lambda: _empty(3))
    quat: np.ndarray = field(default_factory=lambda: _empty(4))

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class VectorSeries:
    """A timestamped (N, k) series, e.g. gyro rad/s (k = 3) or battery V (k = 1)."""

    t: np.ndarray
    onboard_ms: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class ReferenceSeries:
    """Reference samples: ``traj_t`` s since trajectory start, pos (N, 3) m, vel (N, 3) m/s."""

    t: np.ndarray = field(default_factory=lambda: _empty())
    traj_t: np.ndarray = field(default_factory=lambda: _empty())
    pos: np.ndarray = field(default_factory=lambda: _empty(3))
    vel: np.ndarray = field(default_factory=lambda: _empty(3))

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class LogBlockSeries:
    """One raw cflib log block: ``columns`` maps ``group.var`` to (N,) values in firmware units,
    in the block's variable order."""

    name: str
    t: np.ndarray
    onboard_ms: np.ndarray
    columns: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class Event:
    """A flight-phase event at host time ``t`` s."""

    t: float
    phase: str
    detail: str = ""


@dataclass(frozen=True)
class Stamped:
    """A timestamped record that is not a number series (setpoint, command, params, log line)."""

    t: float
    kind: str
    data: dict[str, Any]


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of the file: its topic, schema name and how many messages were read."""

    topic: str
    schema: str
    count: int


@dataclass
class FlightLog:
    """Everything read back from one flight log.

    ``complete`` is False when the file ended early (a killed writer, a cut copy), a chunk or
    record was corrupt, or its summary and indexes disagree with its data (what Foxglove's
    indexed reader refuses); ``warnings`` then says how much was recovered and ``damage`` lists
    each problem with its byte offset.  ``bytes_read`` counts the bytes of the records that
    were read whole.
    """

    path: str
    complete: bool
    file_size: int
    bytes_read: int
    corrupt_chunks: int
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    channels: list[ChannelInfo]
    state: StateSeries
    reference: ReferenceSeries
    gyro: VectorSeries | None
    battery: VectorSeries | None
    log_blocks: dict[str, LogBlockSeries]
    events: list[Event]
    setpoints: list[Stamped]
    hl_commands: list[Stamped]
    params: list[Stamped]
    messages: list[Stamped]
    damage: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    drones: list[str] = field(default_factory=list)
    """A fleet log's drones (their topic tokens, fleet-file order); empty for one drone's log."""
    drone: str | None = None
    """The drone of a fleet log this reading is of; None for one drone's log or the whole file."""
    message_span: tuple[float, float] | None = None
    """First and last log time of any message read, s (the span of a fleet log read whole)."""

    @property
    def info(self) -> dict[str, str]:
        """The flight's provenance (the ``cfrl.flight`` metadata record), empty if missing."""
        return self.metadata.get(METADATA_NAME, {})

    @property
    def message_count(self) -> int:
        """All messages read, every channel."""
        return sum(c.count for c in self.channels)

    @property
    def time_range(self) -> tuple[float, float]:
        """First and last host time of any series with samples, s (NaN, NaN) if none."""
        ts = [a for a in (self.state.t, self.reference.t) if len(a)]
        ts += [b.t for b in self.log_blocks.values() if len(b)]
        ts += [np.array([e.t for e in self.events])] if self.events else []
        if not ts:
            return self.message_span or (float("nan"), float("nan"))
        return float(min(a.min() for a in ts)), float(max(a.max() for a in ts))

    @property
    def duration_s(self) -> float:
        """Span of the recorded samples, s."""
        a, b = self.time_range
        return b - a

    def first_event(self, phase: str, after: float = -np.inf) -> Event | None:
        """The first event of ``phase`` at or after host time ``after``."""
        return next((e for e in self.events if e.phase == phase and e.t >= after), None)
