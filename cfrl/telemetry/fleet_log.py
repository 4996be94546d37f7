"""One MCAP for a whole fleet flight: every drone's channels under its own topic prefix.

:class:`FleetLogWriter` is one crash-safe file (:class:`~cfrl.telemetry.log_writer.CrashSafeWriter`)
that several drones record into at once, each through its own :class:`DroneRecorder` (the full
:class:`~cfrl.telemetry.recorder.FlightRecorder` channel API) on its own thread.  The layout,
for a drone whose topic token is ``cf1``:

- topics: ``/cf/<x>`` becomes ``/cf1/<x>``, and the two top-level topics move under the prefix
  too, ``/tf`` → ``/cf1/tf`` and ``/log`` → ``/cf1/log``, so every channel of a drone is under
  its prefix; the body frame of its ``foxglove.FrameTransform`` is ``cf1`` (one frame per drone
  for Foxglove's 3D panel, where one shared ``cf`` frame would make the drones jump);
- metadata: the drone's records are named ``<record>/<token>`` (``cfrl.flight/cf1``,
  ``cfrl.result/cf1``); ``cfrl.flight`` is the fleet flight's own provenance and
  :data:`FLEET_METADATA` (``cfrl.fleet``) lists the drones (``drones``: the tokens in fleet-file
  order, and ``name.<token>``: each drone's name in the fleet file);
- attachments: the drone's are named ``<token>/<file>`` (``cf1/gains.json``); the fleet's own
  (the fleet file) keep their names.

The single-drone layout (``/cf/...``, one file per flight) is untouched: this module only adds.
:func:`drone_token` makes a fleet-file name topic-safe; :func:`map_topic` and
:func:`unmap_topic` are the mapping both ways (the reader uses the second).
"""

from __future__ import annotations

import contextlib
import re
import threading
from collections.abc import Iterable, Mapping
from types import TracebackType
from typing import Any

from cfrl.errors import ConfigError, LogWriteError
from cfrl.telemetry import schemas as S
from cfrl.telemetry.log_writer import CrashSafeWriter
from cfrl.telemetry.recorder import FlightRecorder

FLEET_METADATA = "cfrl.fleet"
"""The metadata record that makes a log a fleet log: ``drones`` (tokens, comma-separated) and
``name.<token>`` (each drone's fleet-file name)."""

_UNSAFE = re.compile(r"[^A-Za-z0-9_]")
_CF = "/cf/"


def drone_token(name: str) -> str:
    """``name`` as a topic-safe token: letters, digits and ``_`` (anything else becomes ``_``)."""
    token = _UNSAFE.sub("_", str(name).strip())
    if not token.strip("_"):
        raise ConfigError(f"drone name {name!r} has no letter or digit to name its topics by")
    return token


def drone_tokens(names: Iterable[str]) -> dict[str, str]:
    """Each name's token; two names that sanitise to one token are refused (their channels
    would mix)."""
    out: dict[str, str] = {}
    for name in names:
        token = drone_token(name)
        other = next((n for n, t in out.items() if t == token), None)
        if other is not None:
            raise ConfigError(f"drones {other!r} and {name!r} would share the log prefix /{token}/; "
                              "rename one in the fleet file")
        out[name] = token
    return out


def map_topic(topic: str, token: str) -> str:
    """A single-drone topic under the drone's prefix (``/cf/state`` → ``/cf1/state``)."""
    if topic.startswith(_CF):
        return f"/{token}/{topic[len(_CF):]}"
    return f"/{token}{topic}"  # /tf, /log


def unmap_topic(topic: str, token: str) -> str | None:
    """The single-drone topic of one of ``token``'s channels, or None if it is not the drone's."""
    head = f"/{token}/"
    if not topic.startswith(head):
        return None
    rest = topic[len(head):]
    if rest in ("tf", "log"):
        return "/" + rest
    return _CF + rest


class FleetLogWriter(CrashSafeWriter):
    """The fleet flight's one file: the constructor's arguments are
    :class:`~cfrl.telemetry.recorder.FlightRecorder`'s (``metadata``: the fleet flight's
    provenance; ``attachments``: the fleet file), plus ``drones``, the names in fleet-file order.
    Call :meth:`drone` once per drone, then :meth:`close` once every drone has landed."""

    def __init__(self, path: Any, metadata: Mapping[str, Any] | None = None,
                 attachments: Mapping[str, bytes] | None = None, *, drones: Iterable[str] = (),
                 **kwargs: Any) -> None:
        self.tokens = drone_tokens(drones)
        if not self.tokens:
            raise ConfigError("a fleet log needs at least one drone")
        super().__init__(path, metadata, attachments, **kwargs)
        self.add_metadata(FLEET_METADATA, {"drones": ",".join(self.tokens.values()),
                                           **{f"name.{t}": n for n, t in self.tokens.items()}})

    def __enter__(self) -> FleetLogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is None:
            self.close()
            return
        with contextlib.suppress(LogWriteError):  # never over the exception already raised
            self.close()

    def drone(self, name: str, metadata: Mapping[str, Any] | None = None,
              attachments: Mapping[str, bytes] | None = None) -> DroneRecorder:
        """The recorder of drone ``name`` (one of ``drones``): its provenance as
        ``cfrl.flight/<token>``, its attachments as ``<token>/<file>``."""
        if name not in self.tokens:
            raise ConfigError(f"drone {name!r} is not in this fleet log ({', '.join(self.tokens)})")
        return DroneRecorder(self, self.tokens[name], metadata, attachments)


class DroneRecorder(FlightRecorder):
    """One drone's channels in a :class:`FleetLogWriter`: the recorder's API, every topic under
    the drone's prefix.  Closing it ends this drone's recording only (later writes are dropped
    and counted, as after a recorder's close); the file is the fleet writer's to close."""

    def __init__(self, log: FleetLogWriter, token: str, metadata: Mapping[str, Any] | None,
                 attachments: Mapping[str, bytes] | None) -> None:
        # Not CrashSafeWriter.__init__: no file of its own; the state the channel API reads.
        self._log = log
        self.token = token
        self.path = log.path
        self._clock = log._clock
        self._lock = threading.RLock()
        self._block_vars: dict[str, tuple[str, ...]] = {}
        self._closed = False
        self._failure_raised = False
        self.dropped_after_close = 0
        info = {k: str(v) for k, v in (metadata or {}).items() if v is not None}
        info["drone"] = token
        log.add_metadata(f"{S.METADATA_NAME}/{token}", info)
        for name, data in (attachments or {}).items():
            log.attach(f"{token}/{name}", data)

    def close(self) -> None:
        """End this drone's recording; raises the file's write failure once, as a recorder's
        close does, so each drone's summary says its log failed."""
        with self._lock:
            self._closed = True
            failure = self._log.failure
            if failure is None or self._failure_raised:
                return
            self._failure_raised = True
        raise LogWriteError(failure.describe(), failure)

    @property
    def failure(self) -> Any:
        return self._log.failure

    @property
    def counts(self) -> dict[str, int]:
        """This drone's messages so far, by its (prefixed) topic."""
        head = f"/{self.token}/"
        return {t: n for t, n in self._log.counts.items() if t.startswith(head)}

    def flush(self) -> None:
        self._log.flush()

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        self._log.add_metadata(f"{name}/{self.token}", data)

    def attach(self, name: str, data: bytes, media_type: str | None = None) -> None:
        self._log.attach(f"{self.token}/{name}", data, media_type)

    def _body_frame(self) -> str:
        return self.token

    def _write(self, topic: str, schema_name: str, host_t: float, payload: dict[str, Any],
               schema: dict[str, Any] | None = None) -> None:
        with self._lock:
            if self._closed:
                self.dropped_after_close += 1
                return
        self._log._write(map_topic(topic, self.token), schema_name, host_t, payload, schema)


__all__ = ["FLEET_METADATA", "DroneRecorder", "FleetLogWriter", "drone_token", "drone_tokens",
           "map_topic", "unmap_topic"]
