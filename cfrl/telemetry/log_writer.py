"""The crash-safe MCAP writer under :class:`~cfrl.telemetry.recorder.FlightRecorder`: one file,
flushed often enough that a crash loses at most half a second, and a write failure kept, never
raised into the flight.

:class:`CrashSafeWriter` owns the file, the mcap writer, the flush thread and the failure
bookkeeping, and writes one JSON message to a topic (``_write``); the recorder's channel API
(state, gyro, events, …) is built on it in :mod:`cfrl.telemetry.recorder`.  Design notes:

- Chunked MCAP with zstd, and the chunk in progress is closed and flushed to the OS at least
  every ``flush_period_s`` (0.5 s): by a check on every write and by a small background thread
  for the quiet moments.  A killed process therefore loses at most the last 0.5 s; a linear
  read of the file recovers everything before it (see :func:`cfrl.telemetry.reader.read_flight`).
  Measured (SIGKILL after ~4 s of 100 Hz state): this layout lost the last 0.10-0.24 s and
  read back; unchunked records flushed every 0.5 s lost about as little but took 9x the bytes
  per message (no compression); the mcap default (1 MiB chunks, no flush) left an empty file.
- Metadata and attachments are written outside chunks as soon as they are given, so even a
  file killed in its first second says what flight it was.
- A write failure after the file was created (disk full, a device gone) never raises into the
  flight's threads: the recorder keeps :attr:`CrashSafeWriter.failure` (a :class:`LogWriteFailure`:
  the OS's words and how many bytes and seconds of flight are safely on disk), drops what comes
  after it, and :meth:`~CrashSafeWriter.close` raises :class:`~cfrl.errors.LogWriteError` carrying
  it, so the caller can still report the flight's results and say how much log is recoverable.
- Every method is thread-safe (cflib calls log callbacks from its own thread).
"""

from __future__ import annotations

import contextlib
import io
import json
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from cfrl import __version__
from cfrl.errors import ConfigError, LogFileError, LogWriteError
from cfrl.telemetry import schemas as S

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

_MEDIA_TYPES = {".json": "application/json", ".yaml": "application/yaml", ".yml": "application/yaml",
                ".txt": "text/plain", ".csv": "text/csv", ".png": "image/png"}


def _package_version(name: str) -> str:
    # Read from the installed metadata: telemetry must not import cflib itself.
    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"



@dataclass(frozen=True)
class LogWriteFailure:
    """A flight log whose writing failed part-way.

    ``error``: the OS's words.  ``failed_at_s``: host time of the failure (s since the UNIX
    epoch).  ``bytes_safe``: bytes handed to the OS by the last successful flush; a linear read
    (``cfrl logs check``) recovers the flight up to there.  ``first_s`` / ``safe_until_s``: host
    times of the first message and of the last one inside those bytes (None if none).
    ``dropped``: messages not written because of the failure (counted up to ``close()``).
    """

    path: str
    error: str
    failed_at_s: float
    bytes_safe: int
    first_s: float | None
    safe_until_s: float | None
    dropped: int

    @property
    def recoverable_s(self) -> float:
        """Seconds of recording safely on disk."""
        if self.first_s is None or self.safe_until_s is None:
            return 0.0
        return max(0.0, self.safe_until_s - self.first_s)

    def describe(self) -> str:
        """One line: what failed and how much of the log is recoverable."""
        lost = f"; {self.dropped:,} later messages were not recorded" if self.dropped else ""
        if self.bytes_safe <= 0 or self.safe_until_s is None:
            return (f"writing flight log {self.path} failed ({self.error}); nothing of the flight "
                    f"is on disk{lost}")
        return (f"writing flight log {self.path} failed ({self.error}); the first "
                f"{self.recoverable_s:.1f} s of the recording ({self.bytes_safe:,} bytes) are on disk and "
                f"readable (cfrl logs check {self.path}){lost}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields, for a command's summary."""
        return {"path": self.path, "error": self.error, "bytes_safe": self.bytes_safe,
                "recoverable_s": round(self.recoverable_s, 3), "dropped_messages": self.dropped,
                "message": self.describe()}


class _Discard(io.RawIOBase):
    """Where a stream-only recorder (``path=None``) writes: counts the bytes, keeps nothing."""

    def __init__(self) -> None:
        self._n = 0

    def writable(self) -> bool:
        return True

    def write(self, b: Any) -> int:
        n = len(memoryview(b))
        self._n += n
        return n

    def tell(self) -> int:
        return self._n


class CrashSafeWriter:
    """One flight log's file, written crash-safe (see the module docstring).

    The constructor's arguments are :class:`~cfrl.telemetry.recorder.FlightRecorder`'s: it
    creates the file, writes the ``cfrl.flight`` metadata record and the attachments, and starts
    the flush thread.  Subclasses write messages with ``_write(topic, schema_name, host_t,
    payload)``.
    """

    def __init__(
        self,
        path: str | Path | None,
        metadata: Mapping[str, Any] | None = None,
        attachments: Mapping[str, bytes] | None = None,
        *,
        live: Any = None,
        flush_period_s: float = 0.5,
        chunk_size: int = 128 * 1024,
        compression: str = "zstd",
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not 0 < flush_period_s <= 1.0:
            raise ConfigError("flush_period_s must be in (0, 1] s so a crash loses at most a second")
        if compression not in _COMPRESSION:
            raise ConfigError(f"compression must be one of {', '.join(_COMPRESSION)}, got {compression!r}")
        self.path = Path(path) if path is not None else Path("(live view only)")
        self._live = live
        self._clock = clock
        self._period = float(flush_period_s)
        self._lock = threading.RLock()
        self._channels: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._block_vars: dict[str, tuple[str, ...]] = {}
        self._closed = False
        self._dirty = False
        self.dropped_after_close = 0
        self.live_errors = 0
        self._live_schemas: dict[str, bytes] = {}
        self._failure: LogWriteFailure | None = None
        self._failure_raised = False
        self._dropped_failed = 0
        self._first_t: float | None = None
        self._last_t: float | None = None
        self._safe: tuple[int, float | None] = (0, None)  # (bytes, host time) at the last flush
        try:
            if path is None:
                self._file: Any = io.BufferedWriter(_Discard())
                compression = "none"  # nothing is kept: do not spend CPU compressing it
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise LogFileError(f"cannot create flight log {self.path}: {exc.strerror or exc}") from exc
        # Data-section CRC on: with it and the summary CRC every byte of a closed log is covered,
        # so `logs check` can tell any altered byte from an intact file.
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression],
                              enable_data_crcs=True)
        self._last_flush = time.monotonic()
        self._stop = threading.Event()
        try:
            self._io(lambda: self._writer.start(profile="", library=f"cfrl {__version__}"))
            info = {k: str(v) for k, v in (metadata or {}).items() if v is not None}
            info.setdefault("cfrl_version", __version__)
            info.setdefault("cflib_version", _package_version("cflib"))
            info.setdefault("start_utc", datetime.fromtimestamp(self._clock(), UTC).isoformat())
            info["log_format_version"] = S.LOG_FORMAT_VERSION
            self.add_metadata(S.METADATA_NAME, info)
            for name, data in (attachments or {}).items():
                self.attach(name, data)
            if self._failure is not None:
                raise LogFileError(f"cannot write flight log {self.path}: {self._failure.error}")
        except BaseException:
            self._closed = True
            # Closing flushes the buffer, which fails again on a full device: keep the first error.
            with contextlib.suppress(OSError):
                self._file.close()
            raise
        self._flusher = threading.Thread(target=self._flush_loop, name="cfrl-flight-recorder",
                                         daemon=True)
        self._flusher.start()

    # -- lifecycle ---------------------------------------------------------------------------

    def close(self) -> None:
        """Write the summary and index and close the file (idempotent).

        Raises :class:`~cfrl.errors.LogWriteError` (once) if any write failed: the file then
        holds what was flushed before the failure and no summary; ``failure`` says how much."""
        with self._lock:
            if self._closed:
                self._raise_failure()
                return
            self._closed = True
        self._stop.set()
        if self._flusher.is_alive() and threading.current_thread() is not self._flusher:
            self._flusher.join(timeout=2.0)
        with self._lock:
            try:
                if self._failure is None:
                    self._io(self._writer.finish)
            except LogWriteError:
                pass  # recorded in self._failure, raised below
            finally:
                with contextlib.suppress(OSError):
                    self._file.close()
            self._raise_failure()

    @property
    def failure(self) -> LogWriteFailure | None:
        """The write failure, if one happened (with ``dropped`` counted up to now)."""
        f = self._failure
        if f is None:
            return None
        return LogWriteFailure(f.path, f.error, f.failed_at_s, f.bytes_safe, f.first_s, f.safe_until_s,
                               self._dropped_failed)

    def _raise_failure(self) -> None:
        failure = self.failure
        if failure is not None and not self._failure_raised:
            self._failure_raised = True
            raise LogWriteError(failure.describe(), failure)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, by topic."""
        with self._lock:
            return dict(self._counts)

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS now."""
        with self._lock:
            if not self._closed and self._failure is None:
                with contextlib.suppress(LogWriteError):
                    self._flush_locked()

    # -- provenance --------------------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """A named metadata record of string values (e.g. a result summary at the end)."""
        record = {str(k): str(v) for k, v in data.items() if v is not None}
        self._write_now(lambda: self._writer.add_metadata(name, record))

    def attach(self, name: str, data: bytes, media_type: str | None = None) -> None:
        """Attach a file's bytes (media type guessed from ``name`` when not given)."""
        if not isinstance(data, bytes | bytearray):
            raise ConfigError(f"attachment {name!r} must be bytes, got {type(data).__name__}")
        mt = media_type or _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")
        now = S.seconds_to_ns(self._clock())
        self._write_now(lambda: self._writer.add_attachment(create_time=now, log_time=now, name=name,
                                                            media_type=mt, data=bytes(data)))

    # -- internals ---------------------------------------------------------------------------

    def _write_now(self, op: Callable[[], Any]) -> None:
        """Run one record write and flush it at once (metadata and attachments are rare and
        must survive a crash right after); after an earlier write failure it is counted as
        dropped, like a message."""
        with self._lock:
            self._check_open()
            if self._failure is not None:
                self._dropped_failed += 1
                return
            with contextlib.suppress(LogWriteError):
                self._io(op)
                self._io(self._file.flush)

    def _check_open(self) -> None:
        if self._closed:
            raise LogFileError(f"flight log {self.path} is already closed")

    def _io(self, fn: Callable[[], Any]) -> Any:
        """Run one write; an OSError becomes the recorder's failure (kept, then raised)."""
        try:
            return fn()
        except OSError as exc:
            if self._failure is None:
                bytes_safe, until = self._safe
                self._failure = LogWriteFailure(str(self.path), exc.strerror or str(exc), time.time(),
                                                bytes_safe, self._first_t, until, 0)
            raise LogWriteError(f"writing flight log {self.path} failed: {exc.strerror or exc}",
                                self._failure) from exc

    def _write(self, topic: str, schema_name: str, host_t: float, payload: dict[str, Any],
               schema: dict[str, Any] | None = None) -> None:
        data = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
        ns = S.seconds_to_ns(host_t)
        with self._lock:
            if self._closed:
                # A late cflib callback after landing is harmless; count it rather than raise
                # in cflib's thread.
                self.dropped_after_close += 1
                return
            if self._live is not None:
                self._publish(topic, schema_name, schema, data, ns)
            if self._failure is not None:
                self._dropped_failed += 1
                return
            try:
                self._write_locked(topic, schema_name, ns, host_t, data, schema)
            except LogWriteError:
                self._dropped_failed += 1  # kept in self._failure; the flight goes on

    def _publish(self, topic: str, schema_name: str, schema: dict[str, Any] | None, data: bytes,
                 ns: int) -> None:
        body = self._live_schemas.get(topic)
        if body is None:
            body = S.schema_bytes(schema if schema is not None else S.SCHEMAS[schema_name])
            self._live_schemas[topic] = body
        try:
            self._live.publish(topic, schema_name, body, data, ns)
        except Exception:  # noqa: BLE001 - a viewer problem must never touch the flight or the log
            self.live_errors += 1

    def _write_locked(self, topic: str, schema_name: str, ns: int, host_t: float, data: bytes,
                      schema: dict[str, Any] | None) -> None:
        ch = self._channels.get(topic)
        if ch is None:
            body = S.schema_bytes(schema if schema is not None else S.SCHEMAS[schema_name])
            sid = self._io(lambda: self._writer.register_schema(
                name=schema_name, encoding=SchemaEncoding.JSONSchema, data=body))
            ch = self._io(lambda: self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.JSON, schema_id=sid))
            self._channels[topic] = ch
        n = self._counts.get(topic, 0)
        self._io(lambda: self._writer.add_message(channel_id=ch, log_time=ns, data=data,
                                                  publish_time=ns, sequence=n))
        self._counts[topic] = n + 1
        self._first_t = host_t if self._first_t is None else min(self._first_t, host_t)
        self._last_t = host_t if self._last_t is None else max(self._last_t, host_t)
        self._dirty = True
        if time.monotonic() - self._last_flush >= self._period:
            self._flush_locked()

    def _flush_locked(self) -> None:
        if self._dirty:
            self._io(self._writer.flush)
            self._dirty = False
            self._safe = (self._file.tell(), self._last_t)
        self._last_flush = time.monotonic()

    def _flush_loop(self) -> None:
        # Covers the quiet moments (waiting for a takeoff, a blocking cflib call) when no write
        # comes along to trigger the flush.
        while not self._stop.wait(self._period / 2):
            with self._lock:
                if self._closed:
                    return
                if self._failure is not None:
                    return
                if self._dirty and time.monotonic() - self._last_flush >= self._period / 2:
                    try:
                        self._flush_locked()
                    except LogWriteError:
                        return  # kept in self._failure; close() raises it
