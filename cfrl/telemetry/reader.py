"""Read a flight log back, as far as it goes, and say exactly what is wrong with it.

One linear pass over the records (:func:`cfrl.telemetry.mcap_scan.scan`: file order, no summary
needed), so a file whose writer was killed reads up to its last whole record; a corrupt chunk
costs that chunk only, and damaged framing is skipped to the next intact chunk.  The file is then
checked against its own summary and indexes (summary CRC, chunk and message indexes, statistics),
because Foxglove reads through those: a log is ``complete`` only if an indexed reader can trust
it.  The result is a :class:`~cfrl.telemetry.flightlog.FlightLog`.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Attachment, Channel, Message, Metadata, Schema

from cfrl.errors import LogFileError
from cfrl.telemetry import schemas as S
from cfrl.telemetry.fleet_log import FLEET_METADATA, unmap_topic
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
from cfrl.telemetry.mcap_scan import ScanResult, scan

_LEVEL_NAMES = {v: k for k, v in S.LOG_LEVELS.items()}


def _f(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _xyz(d: dict[str, Any]) -> tuple[float, float, float]:
    return _f(d.get("x")), _f(d.get("y")), _f(d.get("z"))


def _ms(v: Any) -> float:
    return float("nan") if v is None else float(v)


class _Collector:
    """Sorts decoded messages into per-topic lists while the file is read.

    ``token``: read one drone of a fleet log (:mod:`cfrl.telemetry.fleet_log`): its channels
    under their single-drone topics, its metadata and attachments under their plain names; the
    other drones' are left out."""

    def __init__(self, token: str | None = None) -> None:
        self.token = token
        self.foreign: set[int] = set()  # other drones' channels
        self.own_metadata: dict[str, dict[str, str]] = {}
        self.span: tuple[float, float] | None = None
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        self.counts: dict[int, int] = defaultdict(int)
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.rows: dict[str, list[Any]] = defaultdict(list)
        self.blocks: dict[str, list[tuple[float, float, dict[str, Any]]]] = defaultdict(list)
        self.undecodable = 0
        self.pending: list[Message] = []  # channel not yet seen (its chunk lost; the summary may have it)
        self._handlers: dict[str, Callable[[float, dict[str, Any]], None]] = {
            S.TOPIC_STATE: self._state, S.TOPIC_REFERENCE: self._reference, S.TOPIC_GYRO: self._gyro,
            S.TOPIC_BATTERY: self._battery, S.TOPIC_EVENTS: self._event,
            S.TOPIC_SETPOINT: lambda t, m: self.rows["setpoint"].append(
                Stamped(t, str(m.get("kind", "")), dict(m.get("values", {})))),
            S.TOPIC_HL_COMMAND: lambda t, m: self.rows["hl"].append(
                Stamped(t, str(m.get("kind", "")), dict(m.get("args", {})))),
            S.TOPIC_PARAMS: lambda t, m: self.rows["params"].append(
                Stamped(t, "params", dict(m.get("params", {})))),
            S.TOPIC_LOG: self._log,
        }

    def add(self, rec: Any) -> None:
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            topic = rec.topic if self.token is None else unmap_topic(rec.topic, self.token)
            if topic is None:
                self.foreign.add(rec.id)
            else:
                self.channels[rec.id] = (topic, self.schemas.get(rec.schema_id, ""))
        elif isinstance(rec, Message):
            self._message(rec)
        elif isinstance(rec, Metadata):
            name, own = self._own(rec.name)
            if name is not None:
                (self.own_metadata if own else self.metadata)[name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            name, _ = self._own(rec.name)
            if name is not None:
                self.attachments[name] = bytes(rec.data)

    def _own(self, name: str) -> tuple[str | None, bool]:
        """A metadata or attachment name as this reading sees it: (plain name, the drone's own),
        or (None, False) for another drone's."""
        if self.token is None or "/" not in name:
            return name, False
        head, tail = name.split("/", 1)
        if head == self.token:
            return tail, True  # an attachment: <token>/<file>
        base, who = name.rsplit("/", 1)
        if who == self.token:
            return base, True  # a metadata record: <record>/<token>
        return None, False

    def finish(self) -> None:
        """Decode the messages whose channel record came later (from the summary's copy)."""
        pending, self.pending = self.pending, []
        # the drone's own records override the fleet's (its cfrl.flight over the fleet's)
        self.metadata.update(self.own_metadata)
        for msg in pending:
            if msg.channel_id in self.foreign:
                continue
            if msg.channel_id in self.channels:
                self._message(msg)
            else:
                self.undecodable += 1

    def _message(self, msg: Message) -> None:
        if msg.channel_id in self.foreign:
            return
        if msg.channel_id not in self.channels:
            self.pending.append(msg)
            return
        self.counts[msg.channel_id] += 1
        t_s = msg.log_time / 1e9
        self.span = (t_s, t_s) if self.span is None else (min(self.span[0], t_s), max(self.span[1], t_s))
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

    def _log(self, t: float, m: dict[str, Any]) -> None:
        if m.get("name") == S.PHASE_LOG_NAME:
            return  # the foxglove.Log copy of a phase event; the event itself is on /cf/events
        level = _LEVEL_NAMES.get(int(m.get("level", 0)), "unknown")
        self.rows["log"].append(Stamped(t, level, {"message": str(m.get("message", "")),
                                                   "name": str(m.get("name", ""))}))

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


def _fleet(records: list[Any]) -> dict[str, str]:
    """The tokens of a fleet log's drones mapped to their fleet-file names; {} for a single
    drone's log."""
    for rec in records:
        if isinstance(rec, Metadata) and rec.name == FLEET_METADATA:
            tokens = [t for t in rec.metadata.get("drones", "").split(",") if t]
            return {t: rec.metadata.get(f"name.{t}", t) for t in tokens}
    return {}


def _token(p: Path, drones: dict[str, str], drone: str) -> str:
    if not drones:
        raise LogFileError(f"{p} is a single drone's log, not a fleet log: it has no drone {drone!r}")
    if drone in drones:
        return drone
    by_name = [t for t, n in drones.items() if n == drone]
    if by_name:
        return by_name[0]
    raise LogFileError(f"{p} has no drone {drone!r}; its drones: {', '.join(drones)}")


def read_flight(path: str | Path, drone: str | None = None, *, fleet_overview: bool = False) -> FlightLog:
    """Read the flight log at ``path``; in a fleet log (:mod:`cfrl.telemetry.fleet_log`), the
    flight of ``drone`` (its name in the fleet file or its topic token), as if it had its own log.

    Raises :class:`~cfrl.errors.LogFileError` for a missing file, a file that is not MCAP, or
    one with no flight in it (no ``cfrl.State`` samples); for a fleet log without ``drone``
    (naming its drones) unless ``fleet_overview``, which reads the whole file as it is (every
    channel, no flight series required: ``logs info`` and ``logs check``); and for a ``drone``
    the log does not have.  ``FlightLog.drones`` lists a fleet log's drones.  A truncated or
    partly corrupt file is read as far as it goes; the result has ``complete=False`` and a
    warning saying how much was recovered.
    """
    p = Path(path)
    if not p.is_file():
        raise LogFileError(f"{p}: no such file" if not p.exists() else f"{p} is not a file")
    size = p.stat().st_size
    if size == 0:
        raise LogFileError(f"{p} is empty (not an MCAP file; a writer that died before its first "
                           "flush leaves this)")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise LogFileError(f"cannot read {p}: {exc.strerror or exc}") from exc
    res = scan(data)
    if not res.magic_ok and not res.records:
        raise LogFileError(f"{p} is not an MCAP file (it does not start with the MCAP magic)")
    drones = _fleet(res.records)
    token = _token(p, drones, drone) if drone is not None else None
    if drones and token is None and not fleet_overview:
        raise LogFileError(f"{p} is a fleet log of {len(drones)} drones ({', '.join(drones)}): "
                           "choose one (--drone NAME)")
    overview = bool(drones) and token is None
    col = _Collector(token)
    for rec in res.records:
        col.add(rec)
    col.finish()
    good = res.bytes_read - res.skipped_bytes
    complete = (res.closed and not res.damage and not res.index_problems and res.corrupt_chunks == 0
                and not res.trailing_bytes)
    if not col.rows["state"] and not overview:
        if not res.closed or res.damage or res.corrupt_chunks:
            where = (f"was cut off at byte {res.bytes_read:,} of {size:,}" if res.ends_early else
                     f"is damaged ({res.damage[0]})" if res.damage else
                     "ends (its writer stopped before its first flush)")
            raise LogFileError(f"{p} {where} before any flight data; nothing to recover")
        raise LogFileError(f"{p} holds no flight: no {S.SCHEMA_STATE} messages on {S.TOPIC_STATE}")
    ref = _reference_series(col.rows["reference"])
    log = FlightLog(
        path=str(p), complete=complete, file_size=size, bytes_read=good, corrupt_chunks=res.corrupt_chunks,
        metadata=col.metadata, attachments=col.attachments,
        channels=[ChannelInfo(topic, schema, col.counts.get(cid, 0))
                  for cid, (topic, schema) in sorted(col.channels.items())],
        state=_state_series(col.rows["state"]), reference=ref,
        gyro=_vector(col.rows["gyro"], 5), battery=_vector(col.rows["battery"], 3),
        log_blocks={n: _block_series(n, r) for n, r in col.blocks.items()},
        events=sorted(col.rows["events"], key=lambda e: e.t),
        setpoints=col.rows["setpoint"], hl_commands=col.rows["hl"], params=col.rows["params"],
        messages=col.rows["log"], damage=[*res.damage, *res.index_problems],
        drones=list(drones), drone=token, message_span=col.span)
    if not complete:
        log.warnings.append(f"{p.name}: {_what(res, size)}; recovered {log.duration_s:.1f} s of flight "
                            f"({len(log.state)} state samples, {log.message_count} messages)")
        log.warnings += [f"{p.name}: {d}" for d in res.damage if "fails its CRC or" not in d]
        if res.index_problems:
            log.warnings.append(f"{p.name}: its summary or index does not match its data, so readers "
                                "that go by the index (Foxglove's @mcap/core) refuse or misread it: "
                                + "; ".join(res.index_problems))
    if res.corrupt_chunks:
        log.warnings.append(f"{p.name}: skipped {res.corrupt_chunks} corrupt chunk(s) (CRC mismatch "
                            "or undecompressable data; the chunks around them were read)")
    if col.undecodable:
        log.warnings.append(f"{p.name}: skipped {col.undecodable} undecodable message(s)")
    return log


def _what(res: ScanResult, size: int) -> str:
    """The damage in a few words, for the first warning line."""
    if res.ends_early:
        pct = 100.0 * res.bytes_read / size if size else 0.0
        return f"truncated at byte {res.bytes_read:,} of {size:,} ({pct:.0f} % read)"
    parts = []
    if res.trailing_bytes:
        parts.append(f"{res.trailing_bytes:,} bytes of trailing data after the footer (readers that "
                     "look for the footer at the end of the file, Foxglove's among them, refuse it)")
    if res.corrupt_chunks:
        parts.append(f"{res.corrupt_chunks} chunk(s) fail their CRC")
    if any("fails its CRC or" not in d for d in res.damage):
        skipped = f" ({res.skipped_bytes:,} bytes skipped)" if res.skipped_bytes else ""
        parts.append("damaged records" + skipped)
    if res.index_problems:
        parts.append("its index does not match its data")
    if not res.closed and not parts:
        return "ends without its summary (the writer stopped before closing it)"
    if not res.closed:
        parts.append("it ends without its summary")
    return ", ".join(parts)
