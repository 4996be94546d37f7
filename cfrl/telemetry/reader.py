"""Read a flight log back, as far as it goes.

One linear pass with mcap's non-seeking :class:`~mcap.stream_reader.StreamReader` (file order,
not log-time order, no summary needed), so a file whose writer was killed reads up to its last
whole record.  Chunks are unpacked one by one with their CRC checked, so a corrupt chunk costs
that chunk only.  The result is a :class:`~cfrl.telemetry.flightlog.FlightLog`.
"""

from __future__ import annotations

import json
import struct
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from cfrl.errors import LogFileError
from cfrl.telemetry import schemas as S
from cfrl.telemetry.flightlog import (
    ChannelInfo,
    Event,
    FlightLog,
    LogBlockSeries,
    ReferenceSeries,
    Stamped,
    StateSeries,
    VectorSeries,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_LEVEL_NAMES = {v: k for k, v in S.LOG_LEVELS.items()}

# What a damaged record can raise while being parsed: the stream ends inside it, a length
# field points past anything sensible, a string is not UTF-8, or decompression fails.
_DAMAGE = (EndOfFile, McapError, struct.error, ValueError, UnicodeDecodeError, MemoryError)


def _f(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _xyz(d: dict[str, Any]) -> tuple[float, float, float]:
    return _f(d.get("x")), _f(d.get("y")), _f(d.get("z"))


def _ms(v: Any) -> float:
    return float("nan") if v is None else float(v)


class _Collector:
    """Sorts decoded messages into per-topic lists while the file is read."""

    def __init__(self) -> None:
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        self.counts: dict[int, int] = defaultdict(int)
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.rows: dict[str, list[Any]] = defaultdict(list)
        self.blocks: dict[str, list[tuple[float, float, dict[str, Any]]]] = defaultdict(list)
        self.undecodable = 0
        self._handlers: dict[str, Callable[[float, dict[str, Any]], None]] = {
            S.TOPIC_STATE: self._state, S.TOPIC_REFERENCE: self._reference, S.TOPIC_GYRO: self._gyro,
            S.TOPIC_BATTERY: self._battery, S.TOPIC_EVENTS: self._event,
            S.TOPIC_SETPOINT: lambda t, m: self.rows["setpoint"].append(
                Stamped(t, str(m.get("kind", "")), dict(m.get("values", {})))),
            S.TOPIC_HL_COMMAND: lambda t, m: self.rows["hl"].append(
                Stamped(t, str(m.get("kind", "")), dict(m.get("args", {})))),
            S.TOPIC_PARAMS: lambda t, m: self.rows["params"].append(
                Stamped(t, "params", dict(m.get("params", {})))),
            S.TOPIC_LOG: lambda t, m: self.rows["log"].append(
                Stamped(t, _LEVEL_NAMES.get(int(m.get("level", 0)), "unknown"),
                        {"message": str(m.get("message", "")), "name": str(m.get("name", ""))})),
        }

    def add(self, rec: Any) -> None:
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            self.channels[rec.id] = (rec.topic, self.schemas.get(rec.schema_id, ""))
        elif isinstance(rec, Message):
            self._message(rec)
        elif isinstance(rec, Metadata):
            self.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            self.attachments[rec.name] = bytes(rec.data)

    def _message(self, msg: Message) -> None:
        if msg.channel_id not in self.channels:
            self.undecodable += 1
            return
        self.counts[msg.channel_id] += 1
        topic, _ = self.channels[msg.channel_id]
        handler = self._handlers.get(topic)
        is_block = topic.startswith(S.TOPIC_LOG_BLOCK_PREFIX)
        if handler is None and not is_block:
            return  # pose, tf, scene and foreign channels: counted, not needed for analysis
        try:
            m = json.loads(msg.data)
            t = msg.log_time / 1e9
            if is_block:
                name = str(m.get("block") or topic[len(S.TOPIC_LOG_BLOCK_PREFIX):])
                self.blocks[name].append((t, _ms(m.get("onboard_ms")), dict(m["values"])))
            else:
                handler(t, m)  # type: ignore[misc]
        except (ValueError, KeyError, TypeError, AttributeError):
            self.undecodable += 1

    def _state(self, t: float, m: dict[str, Any]) -> None:
        a, q = m["attitude"], m["orientation"]
        self.rows["state"].append((t, _ms(m.get("onboard_ms")), *_xyz(m["position"]), *_xyz(m["velocity"]),
                                   _f(a.get("roll")), _f(a.get("pitch")), _f(a.get("yaw")),
                                   *_xyz(q), _f(q.get("w"))))

    def _reference(self, t: float, m: dict[str, Any]) -> None:
        self.rows["reference"].append((t, float(m["t"]), *_xyz(m["position"]), *_xyz(m["velocity"])))

    def _gyro(self, t: float, m: dict[str, Any]) -> None:
        self.rows["gyro"].append((t, _ms(m.get("onboard_ms")), _f(m["x"]), _f(m["y"]), _f(m["z"])))

    def _battery(self, t: float, m: dict[str, Any]) -> None:
        self.rows["battery"].append((t, _ms(m.get("onboard_ms")), _f(m["voltage"])))

    def _event(self, t: float, m: dict[str, Any]) -> None:
        self.rows["events"].append(Event(t, str(m["phase"]), str(m.get("detail", ""))))


def _table(rows: list[tuple[float, ...]], width: int) -> np.ndarray:
    arr = np.asarray(rows, dtype=float).reshape(-1, width)
    # Several threads may record; put every series in host-time order.
    return arr[np.argsort(arr[:, 0], kind="stable")]


def _state_series(rows: list[tuple[float, ...]]) -> StateSeries:
    a = _table(rows, 15)
    return StateSeries(t=a[:, 0], onboard_ms=a[:, 1], pos=a[:, 2:5], vel=a[:, 5:8], rpy=a[:, 8:11],
                       quat=a[:, 11:15])


def _reference_series(rows: list[tuple[float, ...]]) -> ReferenceSeries:
    if not rows:
        return ReferenceSeries()
    a = _table(rows, 8)
    return ReferenceSeries(t=a[:, 0], traj_t=a[:, 1], pos=a[:, 2:5], vel=a[:, 5:8])


def _block_series(name: str, rows: list[tuple[float, float, dict[str, Any]]]) -> LogBlockSeries:
    rows = sorted(rows, key=lambda r: r[0])
    names = list(rows[0][2])
    cols = {k: np.array([_f(r[2].get(k)) for r in rows]) for k in names}
    return LogBlockSeries(name=name, t=np.array([r[0] for r in rows]),
                          onboard_ms=np.array([r[1] for r in rows]), columns=cols)


def _vector(rows: list[tuple[float, ...]], width: int) -> VectorSeries | None:
    if not rows:
        return None
    a = _table(rows, width)
    return VectorSeries(t=a[:, 0], onboard_ms=a[:, 1], values=a[:, 2:])


def _scan(f: Any, size: int, col: _Collector) -> tuple[bool, int, int, str]:
    """Feed every readable record to ``col``; return (complete, bytes_read, corrupt, damage)."""
    reader = StreamReader(f, emit_chunks=True, record_size_limit=max(size, 1))
    good, corrupt, footer = 0, 0, False
    try:
        for rec in reader.records:
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception:  # noqa: BLE001 - zstd, lz4, CRC and parse errors all mean "bad chunk"
                    corrupt += 1
                    inner = []
                for r in inner:
                    col.add(r)
            else:
                col.add(rec)
            footer = footer or isinstance(rec, Footer)
            good = f.tell()
    except EndOfFile:
        return False, good, corrupt, "" if not footer else "it ends without the closing magic bytes"
    except _DAMAGE as exc:
        return False, good, corrupt, f"unreadable record after byte {good:,} ({type(exc).__name__})"
    return footer, f.tell(), corrupt, ""  # past the closing magic


def read_flight(path: str | Path) -> FlightLog:
    """Read the flight log at ``path``.

    Raises :class:`~cfrl.errors.LogFileError` for a missing file, a file that is not MCAP, or
    one with no flight in it (no ``cfrl.State`` samples).  A truncated or partly corrupt file
    is read as far as it goes; the result has ``complete=False`` and a warning saying how much
    was recovered.
    """
    p = Path(path)
    if not p.is_file():
        raise LogFileError(f"{p}: no such file" if not p.exists() else f"{p} is not a file")
    size = p.stat().st_size
    if size == 0:
        raise LogFileError(f"{p} is empty (not an MCAP file; a writer that died before its first "
                           "flush leaves this)")
    col = _Collector()
    try:
        with open(p, "rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise LogFileError(f"{p} is not an MCAP file (it does not start with the MCAP magic)")
            f.seek(0)
            complete, good, corrupt, damage = _scan(f, size, col)
    except OSError as exc:
        raise LogFileError(f"cannot read {p}: {exc.strerror or exc}") from exc
    complete = complete and corrupt == 0
    if not col.rows["state"]:
        if not complete:
            where = (f"was cut off at byte {good:,} of {size:,}" if good < size else
                     "ends (its writer stopped before its first flush)")
            raise LogFileError(f"{p} {where} before any flight data; nothing to recover")
        raise LogFileError(f"{p} holds no flight: no {S.SCHEMA_STATE} messages on {S.TOPIC_STATE}")
    ref = _reference_series(col.rows["reference"])
    log = FlightLog(
        path=str(p), complete=complete, file_size=size, bytes_read=good, corrupt_chunks=corrupt,
        metadata=col.metadata, attachments=col.attachments,
        channels=[ChannelInfo(topic, schema, col.counts.get(cid, 0))
                  for cid, (topic, schema) in sorted(col.channels.items())],
        state=_state_series(col.rows["state"]), reference=ref,
        gyro=_vector(col.rows["gyro"], 5), battery=_vector(col.rows["battery"], 3),
        log_blocks={n: _block_series(n, r) for n, r in col.blocks.items()},
        events=sorted(col.rows["events"], key=lambda e: e.t),
        setpoints=col.rows["setpoint"], hl_commands=col.rows["hl"], params=col.rows["params"],
        messages=col.rows["log"])
    if not complete:
        pct = 100.0 * good / size if size else 0.0
        what = (f"truncated at byte {good:,} of {size:,} ({pct:.0f} % read)" if good < size else
                "ends without its summary (the writer stopped before closing it)")
        log.warnings.append(
            f"{p.name}: {what}; recovered {log.duration_s:.1f} s of flight ({len(log.state)} state "
            f"samples, {log.message_count} messages)" + (f"; {damage}" if damage else ""))
    if corrupt:
        log.warnings.append(f"{p.name}: skipped {corrupt} corrupt chunk(s) (CRC mismatch)")
    if col.undecodable:
        log.warnings.append(f"{p.name}: skipped {col.undecodable} undecodable message(s)")
    return log
