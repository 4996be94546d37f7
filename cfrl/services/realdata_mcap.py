"""A real (or replayed) flight as a cfrl flight log, and back.

Writing goes through :class:`cfrl.telemetry.FlightRecorder` with the channels a cfrl flight
has: ``/cf/state`` (the truth when the file has it, else the onboard estimate; metadata
``state_source`` says which), ``/cf/gyro``, ``/cf/battery``, ``/cf/setpoint`` (each position
setpoint as the controller received it, and ``stop`` where the motors stopped),
``/cf/reference`` (the same setpoints: what the flight is judged against), the reference
path, phase events and the raw log blocks in firmware units.  Events: ``takeoff`` and
``trajectory_start`` at the first setpoint, ``trajectory_end`` at the last, ``landed`` when
the motors stop, so ``cfrl compare-logs`` judges the whole flight on its setpoints.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.errors import LogFileError
from cfrl.realdata.flight import Attitude, RealFlight, SetpointStream
from cfrl.telemetry.flightlog import FlightLog
from cfrl.telemetry.recorder import FlightRecorder

# raw log blocks as a cfrl flight names them (cfrl.flight.streams), then the rest by group
_BLOCKS: dict[str, tuple[str, ...]] = {
    "state": tuple(f"stateEstimate.{a}" for a in ("x", "y", "z", "vx", "vy", "vz")),
    "attitude": ("stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw",
                 "gyro.x", "gyro.y", "gyro.z"),
    "stateQuat": tuple(f"stateEstimate.q{a}" for a in "xyzw"),
    "battery": ("pm.vbat",),
    "motor": tuple(f"motor.m{i}" for i in range(1, 5)),
    "ctrltarget": tuple(f"ctrltarget.{a}" for a in ("x", "y", "z", "yaw")),
    "controller": tuple(f"controller.{a}" for a in ("roll", "pitch", "yaw", "cmd_thrust")),
    "acc": tuple(f"acc.{a}" for a in "xyz"),
}
PATH_POINTS = 400
"""At most this many points of the reference path are drawn (Foxglove SceneUpdate)."""


def _blocks(raw: Mapping[str, np.ndarray]) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    used: set[str] = set()
    for name, names in _BLOCKS.items():
        have = tuple(n for n in names if n in raw)
        if have:
            out[name] = have
            used.update(have)
    for var in raw:
        if var not in used:
            out.setdefault(var.split(".", 1)[0], ())
            out[var.split(".", 1)[0]] += (var,)
    return out


def _value(v: float) -> float | int:
    # motor PWM and similar integer logs stay integers, as cflib gives them
    return int(v) if float(v).is_integer() and abs(v) < 2**31 else float(v)


def write_flight_log(flight: RealFlight, out: str | Path, metadata: Mapping[str, Any],
                     attachments: Mapping[str, bytes] | None = None,
                     onboard_ms: np.ndarray | None = None) -> dict[str, int]:
    """Record ``flight`` to ``out`` (MCAP) with ``metadata`` (the ``cfrl.flight`` record);
    returns the message count per topic.  Host times are the flight's start time plus its
    sample times (its start time is 0 when unknown, i.e. 1970)."""
    sp = flight.setpoint
    first, last = sp.window
    t0 = flight.start_unix if flight.start_unix is not None else 0.0
    host = t0 + flight.t
    ref_vel = np.zeros_like(sp.pos)
    if last - first >= 2:
        ref_vel[first:last] = np.gradient(sp.pos[first:last], sp.t[first:last], axis=0)
    blocks = _blocks(flight.raw)
    raw_rows = {k: v.tolist() for k, v in flight.raw.items()}
    ms = None if onboard_ms is None else [int(v) for v in onboard_ms]
    pos, vel, quat = flight.truth.pos.tolist(), flight.truth.vel.tolist(), flight.truth.quat.tolist()
    gyro = None if flight.gyro is None else flight.gyro.tolist()
    vbat = None if flight.vbat is None else flight.vbat.tolist()
    stride = max(1, (last - first) // PATH_POINTS)
    with FlightRecorder(out, {**metadata, "state_source": flight.truth_source},
                        attachments, clock=lambda: float(t0)) as rec:
        for i in range(len(flight.t)):
            ht = float(host[i])
            oms = None if ms is None else ms[i]
            if i == first:
                if last - first >= 2:
                    rec.reference_path(sp.pos[first:last:stride], host_t=ht)
                rec.event("takeoff", "first setpoint", host_t=ht)
                rec.event("trajectory_start", "the recorded setpoint stream", host_t=ht)
            if first <= i < last:
                x, y, z = sp.pos[i]
                rec.setpoint("position", {"x": x, "y": y, "z": z, "yaw": sp.yaw[i]}, host_t=ht)
                rec.reference(sp.t[i] - sp.t[first], sp.pos[i], ref_vel[i], host_t=ht)
            elif i == last:
                rec.setpoint("stop", {}, host_t=ht)
            rec.state(pos[i], vel[i], quaternion=quat[i], host_t=ht, onboard_ms=oms)
            if gyro is not None:
                rec.gyro(gyro[i], host_t=ht, onboard_ms=oms)
            if vbat is not None:
                rec.battery(vbat[i], host_t=ht, onboard_ms=oms)
            for name, names in blocks.items():
                rec.log_block(name, {n: _value(raw_rows[n][i]) for n in names}, host_t=ht,
                              onboard_ms=oms)
            if i == last - 1:
                rec.event("trajectory_end", "last setpoint", host_t=ht)
            if i == last:
                rec.event("landed", "motors stopped", host_t=ht)
        counts = rec.counts
    return counts


def _setpoints_from_log(log: FlightLog, t_host: np.ndarray) -> SetpointStream:
    """The setpoint stream on the state's times: each recorded setpoint held until the next."""
    rows = [s for s in log.setpoints if s.kind in ("position", "full_state", "stop")]
    other = sorted({s.kind for s in log.setpoints} - {"position", "full_state", "stop"})
    if other:
        raise LogFileError(f"{log.path}: has {', '.join(other)} setpoints; replay and calibration "
                           "fly position setpoints only")
    n = len(t_host)
    if rows:
        sp_t = np.array([s.t for s in rows])
        order = np.argsort(sp_t, kind="stable")
        rows = [rows[k] for k in order]
        sp_t = sp_t[order]
        xyz = np.array([[float(s.data.get(a) or 0.0) for a in ("x", "y", "z")] for s in rows])
        yaw = np.array([float(s.data.get("yaw") or 0.0) for s in rows])
        on = np.array([s.kind != "stop" for s in rows])
        idx = np.searchsorted(sp_t, t_host, side="right") - 1
        given = idx >= 0
        j = np.clip(idx, 0, len(rows) - 1)
        active = given & on[j]
        return SetpointStream(t=t_host - t_host[0], pos=np.where(active[:, None], xyz[j], 0.0),
                              yaw=np.where(active, yaw[j], 0.0), active=active)
    ref = log.reference
    if len(ref) < 2:
        raise LogFileError(f"{log.path}: has neither setpoints nor a reference to replay")
    # no streamed setpoints (a high-level flight): the reference stands in for them
    active = (t_host >= ref.t[0]) & (t_host <= ref.t[-1])
    pos = np.stack([np.interp(t_host, ref.t, ref.pos[:, i]) for i in range(3)], axis=1)
    return SetpointStream(t=t_host - t_host[0], pos=np.where(active[:, None], pos, 0.0),
                          yaw=np.zeros(n), active=active)


def flight_from_log(log: FlightLog) -> RealFlight:
    """A cfrl flight log as a :class:`RealFlight` (state, setpoints, gyro, motors, battery)."""
    st = log.state
    if len(st) < 2:
        raise LogFileError(f"{log.path}: fewer than two state samples")
    ok = np.all(np.isfinite(st.pos), axis=1) & np.all(np.isfinite(st.quat), axis=1)
    t_host = st.t[ok]
    if np.any(np.diff(t_host) <= 0):
        order = np.argsort(t_host, kind="stable")
    else:
        order = np.arange(len(t_host))
    t_host = t_host[order]
    pos, vel, quat = st.pos[ok][order], np.nan_to_num(st.vel[ok][order]), st.quat[ok][order]
    motors = None
    blk = log.log_blocks.get("motor")
    if blk is not None and len(blk) >= 2 and all(f"motor.m{i}" in blk.columns for i in range(1, 5)):
        motors = np.stack([np.interp(t_host, blk.t, blk.columns[f"motor.m{i}"]) for i in range(1, 5)], 1)
    gyro = None
    if log.gyro is not None and len(log.gyro) >= 2:
        gyro = np.stack([np.interp(t_host, log.gyro.t, log.gyro.values[:, i]) for i in range(3)], 1)
    vbat = None
    if log.battery is not None and len(log.battery) >= 2:
        vbat = np.interp(t_host, log.battery.t, log.battery.values[:, 0])
    info = log.info
    return RealFlight(
        name=Path(log.path).stem, fmt="mcap", source=log.path, sha256=info.get("source_sha256", ""),
        t=t_host - t_host[0], start_unix=float(t_host[0]), truth=Attitude(pos, vel, quat),
        truth_source=info.get("state_source", "estimate"), setpoint=_setpoints_from_log(log, t_host),
        gyro=gyro, motors=motors, vbat=vbat, metadata=dict(info))
