"""Flight logs in MCAP: the one recording layer every flight command uses, and its reader.

This is the only part of cfrl that imports ``mcap``.  Everything is SI inside: m, m/s, rad,
rad/s, V, s.  Host times are seconds since the UNIX epoch (``time.time()``); ``onboard_ms`` is
the drone's millisecond clock from the cflib log packet, when there is one.

Recording a flight (the flight-operations code)::

    from cfrl.telemetry import FlightRecorder

    meta = {"command": " ".join(sys.argv), "uri": uri, "deck": "flow", "trajectory": "helix",
            "gains_id": gid, "gains_sha256": sha, "policy_id": "", "policy_sha256": "",
            "source": "sim://"}          # cfrl/cflib versions and start time are added
    with FlightRecorder(path, meta, {"gains.json": gains_json_bytes}) as rec:
        rec.params(param_snapshot)                       # {"ctrlMel.kp_xy": 0.4, ...}
        rec.event("preflight", "battery 4.1 V, flow deck, estimator converged")
        rec.hl_command("takeoff", {"height": 0.5, "duration": 2.0})
        rec.event("takeoff")
        rec.reference_path(points)                       # (N, 3) m, drawn in Foxglove
        rec.event("trajectory_start")
        ...  # in the control loop / cflib log callbacks (any thread):
        rec.setpoint("position", {"x": x, "y": y, "z": z, "yaw": yaw}, host_t=t_sent)
        rec.reference(t_traj, ref_pos, ref_vel, host_t=t_sent)
        rec.state(pos, vel, (roll, pitch, yaw), quat_xyzw, host_t=t, onboard_ms=ts)
        rec.gyro(rates_rad_s, host_t=t, onboard_ms=ts)
        rec.battery(vbat, state=pm_state, host_t=t, onboard_ms=ts)
        rec.log_block(logconf.name, data, host_t=t, onboard_ms=ts)   # raw {"group.var": value}
        rec.event("trajectory_end")
        rec.event("landing"); rec.hl_command("land", {...}); rec.event("landed")
        rec.add_metadata("cfrl.result", {"rmse_x_m": "0.012", ...})  # optional, at the end

- Attitude is ZYX Euler in rad, right-handed (positive pitch is nose down: negate the
  firmware's legacy ``stateEstimate.pitch``, and convert its degrees); give the attitude, the
  quaternion (x, y, z, w, body to world) or both.  Gyro in rad/s (the firmware logs deg/s).
- Events: any snake_case phase; the shared ones are in ``schemas.PHASES`` (preflight, takeoff,
  trajectory_start, trajectory_end, landing, landed, abort, link_lost, interrupted, …).
  compare-logs aligns flights on ``trajectory_start`` and judges up to ``trajectory_end``.
- Leaving the ``with`` block by an exception logs one ``foxglove.Log`` error line with its
  reason and closes the file properly; record your own ``abort``/``interrupted`` event first.
- Crash safety: the chunk in progress is flushed to the OS at least every 0.5 s, so a crash
  or ``kill -9`` loses at most the last half second (tested with SIGKILL).  Power loss can
  lose what the OS had not yet written to disk.
- Errors: a file that cannot be created raises :class:`~cfrl.errors.LogFileError`; bad
  arguments raise :class:`~cfrl.errors.ConfigError`.  A write that fails later (disk full) never
  raises into the flight: ``rec.failure`` keeps it with how many bytes and seconds are safely on
  disk, and ``close()`` raises :class:`~cfrl.errors.LogWriteError` carrying it (never over an
  exception that is already ending the ``with`` block).  Writes after ``close()`` (late cflib
  callbacks) are dropped and counted.
- Live view: ``FlightRecorder(path, meta, live=LiveView(8765))`` also streams every message to
  Foxglove (:mod:`cfrl.telemetry.live`); ``path=None`` streams without a file.
- Integrity: :func:`read_flight` checks a log against its own CRCs, summary and indexes
  (:mod:`cfrl.telemetry.mcap_scan`); ``FlightLog.damage`` lists what is wrong, with byte offsets.

Channels (JSON with a ``jsonschema`` schema each; see :mod:`cfrl.telemetry.schemas`):
``/cf/state`` cfrl.State, ``/cf/pose`` foxglove.PoseInFrame, ``/tf`` foxglove.FrameTransform
(world → cf), ``/cf/reference`` cfrl.Reference, ``/cf/reference_path`` foxglove.SceneUpdate,
``/cf/gyro``, ``/cf/battery``, ``/cf/setpoint``, ``/cf/hl_command``, ``/cf/events``,
``/cf/params``, ``/log`` foxglove.Log (messages, and a copy of every phase event),
``/cf/target`` foxglove.SceneUpdate (a hover target) and ``/cf/log/<block>`` cfrl.LogBlock per
raw block.  The foxglove.* schemas are the official ones (:mod:`cfrl.telemetry.official_schemas`).
Provenance: the ``cfrl.flight`` metadata record and the attachments.  A fleet flight's one
file (:class:`~cfrl.telemetry.fleet_log.FleetLogWriter`) holds every drone's channels under its
own prefix (``/cf1/state``, ``/cf1/tf`` …) and ``read_flight(path, drone="cf1")`` reads one back.

Reading: :func:`read_flight` returns a :class:`FlightLog` of numpy arrays (and raises
``LogFileError`` for a non-MCAP file or one with no flight); a truncated file is read as far
as it goes with ``complete=False`` and a warning.  :func:`record_trace` writes a simulated
:class:`~cfrl.sim.closed_loop.FlightTrace` in the same layout; :func:`export_csv` writes the
raw log blocks as cfclient-style CSV.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

# Lazy exports: importing cfrl.telemetry.flightlog (what analysis code needs) must not pull in
# mcap, so the mcap-backed modules load only when one of their names is used.
_EXPORTS = {
    "FlightRecorder": "cfrl.telemetry.recorder",
    "FleetLogWriter": "cfrl.telemetry.fleet_log",
    "read_flight": "cfrl.telemetry.reader",
    "record_trace": "cfrl.telemetry.trace",
    "export_csv": "cfrl.telemetry.export",
    "FlightLog": "cfrl.telemetry.flightlog",
    "Event": "cfrl.telemetry.flightlog",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'cfrl.telemetry' has no attribute {name!r}")
