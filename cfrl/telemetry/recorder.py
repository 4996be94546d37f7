"""The flight recorder: one MCAP file per flight, crash-safe to within half a second.

See the package docstring (:mod:`cfrl.telemetry`) for the API in brief.  This module is the
channel API: one method per kind of record (state, gyro, battery, raw log blocks, setpoints,
high-level commands, the reference, events, the hover target, parameters, log lines), each
checking its arguments and writing its topics.  The file under it, its crash safety and its
write-failure handling are :class:`~cfrl.telemetry.log_writer.CrashSafeWriter`'s (design notes
in :mod:`cfrl.telemetry.log_writer`).

Every method is thread-safe (cflib calls log callbacks from its own thread) and takes host
time ``host_t`` in seconds since the UNIX epoch (default: now) and, where the drone gave one,
its ``onboard_ms`` timestamp.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any

import numpy as np

from cfrl.errors import ConfigError, LogWriteError
from cfrl.telemetry import schemas as S
from cfrl.telemetry.geometry import euler_from_quat, quat_from_euler
from cfrl.telemetry.log_writer import CrashSafeWriter


def _scalar(value: Any) -> int | float | str | None:
    """A parameter or log value for JSON: ints stay ints, NaN/inf become null."""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return S.num(value)
    if isinstance(value, str):
        return value
    raise ConfigError(f"cannot record value {value!r} of type {type(value).__name__}")


def _three(name: str, v: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.size != 3:
        raise ConfigError(f"{name} needs three components, got {arr.size}")
    return arr


class FlightRecorder(CrashSafeWriter):
    """Record one flight to ``path`` (an ``.mcap`` file, parent folders created).

    ``live`` (a :class:`cfrl.telemetry.live.LiveView`) also streams every message, as written,
    to Foxglove viewers; with ``path=None`` the recorder only streams.

    ``metadata`` (strings) is the flight's provenance, stored as the ``cfrl.flight`` metadata
    record together with the cfrl and cflib versions, the UTC start time and the log format
    version; use the keys of :data:`cfrl.telemetry.schemas.META_KEYS` where they apply.
    ``attachments`` maps a file name to its bytes (the gain set, a policy manifest); the media
    type is guessed from the extension.

    ``flush_period_s`` bounds what a crash loses; ``chunk_size`` (bytes) bounds memory between
    flushes; ``compression`` is ``zstd``, ``lz4`` or ``none``; ``clock`` gives host time in s.
    """

    # -- lifecycle ---------------------------------------------------------------------------

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is not None and not self._closed:
            # Leave the reason in the log itself; the caller still sees the exception.
            text = str(exc).splitlines()[0] if str(exc) else ""
            self.message("error", f"recording ended by {exc_type.__name__ if exc_type else 'error'}"
                         + (f": {text}" if text else ""))
        if exc is None:
            self.close()
            return
        # Never let a log failure replace the exception that ended the flight; it stays in
        # `failure` for the caller.
        with contextlib.suppress(LogWriteError):
            self.close()

    # -- measurements ------------------------------------------------------------------------

    def state(
        self,
        position: Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray,
        attitude: Sequence[float] | np.ndarray | None = None,
        quaternion: Sequence[float] | np.ndarray | None = None,
        *,
        host_t: float | None = None,
        onboard_ms: int | None = None,
    ) -> None:
        """One state estimate: ``position`` m and ``velocity`` m/s in the world frame,
        ``attitude`` (roll, pitch, yaw) rad as ZYX Euler angles (right-handed: positive pitch
        is nose down, so negate the firmware's legacy ``stateEstimate.pitch``), and
        ``quaternion`` (x, y, z, w) body to world.  Give either or both of the last two; the
        missing one is computed.  Writes ``cfrl.State``, ``foxglove.PoseInFrame`` and the
        world→cf ``foxglove.FrameTransform``."""
        p, v = _three("position", position), _three("velocity", velocity)
        if attitude is None and quaternion is None:
            raise ConfigError("state needs an attitude or a quaternion")
        q = (np.asarray(quaternion, dtype=float).reshape(4) if quaternion is not None
             else quat_from_euler(_three("attitude", attitude)))  # type: ignore[arg-type]
        rpy = _three("attitude", attitude) if attitude is not None else euler_from_quat(q)
        t = self._now(host_t)
        ts = S.stamp(t)
        pos, qq = S.vec3(p), S.quat(q)
        self._write(S.TOPIC_STATE, S.SCHEMA_STATE, t, {
            "timestamp": ts, "onboard_ms": onboard_ms, "position": pos, "velocity": S.vec3(v),
            "attitude": {"roll": S.num(rpy[0]), "pitch": S.num(rpy[1]), "yaw": S.num(rpy[2])},
            "orientation": qq})
        if all(c is not None for c in (*pos.values(), *qq.values())):
            # Foxglove cannot draw a pose with a null in it; the cfrl.State record keeps the gap.
            self._write(S.TOPIC_POSE, S.SCHEMA_POSE, t, {
                "timestamp": ts, "frame_id": S.WORLD_FRAME,
                "pose": {"position": pos, "orientation": qq}})
            self._write(S.TOPIC_TF, S.SCHEMA_TF, t, {
                "timestamp": ts, "parent_frame_id": S.WORLD_FRAME, "child_frame_id": self._body_frame(),
                "translation": pos, "rotation": qq})

    def gyro(self, rates: Sequence[float] | np.ndarray, *, host_t: float | None = None,
             onboard_ms: int | None = None) -> None:
        """Body rates (x, y, z) in rad/s (the firmware's ``gyro.*`` are deg/s: convert)."""
        w = _three("gyro", rates)
        t = self._now(host_t)
        self._write(S.TOPIC_GYRO, S.SCHEMA_GYRO, t, {
            "timestamp": S.stamp(t), "onboard_ms": onboard_ms, **S.vec3(w)})

    def battery(self, voltage: float, *, state: int | None = None, host_t: float | None = None,
                onboard_ms: int | None = None) -> None:
        """Battery ``voltage`` V and the firmware's ``pm.state`` when known."""
        t = self._now(host_t)
        self._write(S.TOPIC_BATTERY, S.SCHEMA_BATTERY, t, {
            "timestamp": S.stamp(t), "onboard_ms": onboard_ms, "voltage": S.num(voltage),
            "state": None if state is None else int(state)})

    def log_block(self, name: str, values: Mapping[str, Any], *, host_t: float | None = None,
                  onboard_ms: int | None = None) -> None:
        """One packet of the raw cflib log block ``name``: ``values`` keyed ``group.var`` in
        firmware units, as cflib's data callback gives them (``onboard_ms`` is its timestamp).
        A block's variables are fixed by its first packet."""
        if not name or "/" in name:
            raise ConfigError(f"log block name must be non-empty and have no '/', got {name!r}")
        keys = tuple(values)
        with self._lock:
            known = self._block_vars.setdefault(name, keys)
        if keys != known:
            raise ConfigError(f"log block {name!r} changed its variables: {list(known)} -> {list(keys)}")
        t = self._now(host_t)
        self._write(S.block_topic(name), S.SCHEMA_LOG_BLOCK, t, {
            "timestamp": S.stamp(t), "onboard_ms": onboard_ms, "block": name,
            "values": {k: _scalar(v) for k, v in values.items()}}, S.log_block_schema(list(keys)))

    # -- commands and context ----------------------------------------------------------------

    def setpoint(self, kind: str, values: Mapping[str, float], *, host_t: float | None = None) -> None:
        """A streamed setpoint as sent (``position`` x, y, z m and yaw rad; ``velocity_world``;
        ``hover`` …), values in SI units."""
        t = self._now(host_t)
        self._write(S.TOPIC_SETPOINT, S.SCHEMA_SETPOINT, t, {
            "timestamp": S.stamp(t), "kind": str(kind),
            "values": {str(k): S.num(v) for k, v in values.items()}})

    def hl_command(self, kind: str, args: Mapping[str, Any], *, host_t: float | None = None) -> None:
        """A high-level commander call as sent (``takeoff``, ``land``, ``go_to``, ``stop``)."""
        t = self._now(host_t)
        self._write(S.TOPIC_HL_COMMAND, S.SCHEMA_HL_COMMAND, t, {
            "timestamp": S.stamp(t), "kind": str(kind),
            "args": {str(k): _scalar(v) for k, v in args.items()}})

    def reference(self, t: float, position: Sequence[float] | np.ndarray,
                  velocity: Sequence[float] | np.ndarray, *, host_t: float | None = None) -> None:
        """The reference sample the flight is judged against: ``t`` s since trajectory start,
        ``position`` m, ``velocity`` m/s.  Record it at the host time the setpoint was sent
        (compare-logs interpolates it at the state's host times)."""
        ht = self._now(host_t)
        self._write(S.TOPIC_REFERENCE, S.SCHEMA_REFERENCE, ht, {
            "timestamp": S.stamp(ht), "t": float(t), "position": S.vec3(_three("position", position)),
            "velocity": S.vec3(_three("velocity", velocity))})

    def reference_path(self, points: Sequence[Sequence[float]] | np.ndarray, *,
                       host_t: float | None = None) -> None:
        """The whole reference path (N, 3) m as a ``foxglove.SceneUpdate`` line, once per flight."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ConfigError("reference_path needs an (N, 3) array with N >= 2")
        t = self._now(host_t)
        ident = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        line = {"type": 0, "pose": ident, "thickness": 0.005, "scale_invariant": False,
                "points": [S.vec3(p) for p in pts], "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 0.8},
                "colors": [], "indices": []}
        entity = {"timestamp": S.stamp(t), "frame_id": S.WORLD_FRAME, "id": "reference",
                  "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
                  "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [line],
                  "triangles": [], "texts": [], "models": []}
        self._write(S.TOPIC_REFERENCE_PATH, S.SCHEMA_SCENE, t, {"deletions": [], "entities": [entity]})

    def event(self, phase: str, detail: str = "", *, host_t: float | None = None) -> None:
        """A flight-phase event; ``phase`` is snake_case, the shared ones are
        :data:`cfrl.telemetry.schemas.PHASES` (compare-logs aligns on ``trajectory_start`` and
        judges up to ``trajectory_end``)."""
        if not S.PHASE_RE.match(phase):
            raise ConfigError(f"event phase must be snake_case, got {phase!r}")
        t = self._now(host_t)
        self._write(S.TOPIC_EVENTS, S.SCHEMA_EVENT, t, {
            "timestamp": S.stamp(t), "phase": phase, "detail": str(detail)})
        # The same event as a foxglove.Log line, so Foxglove's Log panel follows the flight.
        level = "warning" if phase in S.WARNING_PHASES else "info"
        self._write(S.TOPIC_LOG, S.SCHEMA_LOG, t, {
            "timestamp": S.stamp(t), "level": S.LOG_LEVELS[level],
            "message": phase + (f": {detail}" if detail else ""), "name": S.PHASE_LOG_NAME, "file": "",
            "line": 0})

    def target(self, position: Sequence[float] | np.ndarray, radius: float = 0.05, *,
               host_t: float | None = None) -> None:
        """The hover target ``position`` m as a ``foxglove.SceneUpdate`` sphere of ``radius`` m on
        ``/cf/target`` (Foxglove's 3D panel draws it beside the drone)."""
        p = _three("target", position)
        if not np.isfinite(p).all() or not (0 < radius < 10):
            raise ConfigError("target needs a finite position and a radius in (0, 10) m")
        t = self._now(host_t)
        sphere = {"pose": {"position": S.vec3(p), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                  "size": {"x": 2 * radius, "y": 2 * radius, "z": 2 * radius},
                  "color": {"r": 1.0, "g": 0.4, "b": 0.1, "a": 0.6}}
        entity = {"timestamp": S.stamp(t), "frame_id": S.WORLD_FRAME, "id": "target",
                  "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
                  "arrows": [], "cubes": [], "spheres": [sphere], "cylinders": [], "lines": [],
                  "triangles": [], "texts": [], "models": []}
        self._write(S.TOPIC_TARGET, S.SCHEMA_SCENE, t, {"deletions": [], "entities": [entity]})

    def params(self, snapshot: Mapping[str, Any], *, host_t: float | None = None) -> None:
        """A snapshot of drone parameters keyed ``group.name``."""
        t = self._now(host_t)
        self._write(S.TOPIC_PARAMS, S.SCHEMA_PARAMS, t, {
            "timestamp": S.stamp(t), "params": {str(k): _scalar(v) for k, v in snapshot.items()}})

    def message(self, level: str, text: str, *, host_t: float | None = None) -> None:
        """A human-readable line as ``foxglove.Log`` (level debug, info, warning, error, fatal)."""
        if level not in S.LOG_LEVELS:
            raise ConfigError(f"log level must be one of {', '.join(S.LOG_LEVELS)}, got {level!r}")
        t = self._now(host_t)
        self._write(S.TOPIC_LOG, S.SCHEMA_LOG, t, {
            "timestamp": S.stamp(t), "level": S.LOG_LEVELS[level], "message": str(text),
            "name": "cfrl", "file": "", "line": 0})

    # -- internals ---------------------------------------------------------------------------

    def _body_frame(self) -> str:
        # A fleet log's drone recorder names its own frame (cfrl.telemetry.fleet_log).
        return S.BODY_FRAME

    def _now(self, host_t: float | None) -> float:
        t = self._clock() if host_t is None else float(host_t)
        if not math.isfinite(t) or t < 0:
            raise ConfigError(f"host_t must be seconds since the UNIX epoch, got {host_t!r}")
        return t
