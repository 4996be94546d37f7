"""Flight-log jobs: ``cfrl logs info|check|export`` and ``cfrl compare-logs``.

Each function reads logs through :mod:`cfrl.telemetry`, hands arrays to :mod:`cfrl.analysis`
and returns a report whose ``summary`` is the ``--json`` object.  A truncated log is still
used; the report's :meth:`problem` then returns the :class:`~cfrl.errors.LogTruncatedError`
the command ends with (exit 3) after it has shown what it could.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfrl.analysis.compare import Comparison, FlightSeries, compare
from cfrl.errors import ConfigError, LogTruncatedError
from cfrl.services.outputs import check_folder, check_output, write_with
from cfrl.telemetry.export import export_blocks, export_csv
from cfrl.telemetry.flightlog import FlightLog
from cfrl.telemetry.reader import read_flight

# Metadata keys that identify a flight in a comparison, as the --json keys they become.
IDENTITY = {"command": "command", "gains": "gains_id", "gains_sha256": "gains_sha256",
            "policy": "policy_id", "policy_sha256": "policy_sha256", "deck": "deck", "uri": "uri",
            "source": "source", "trajectory": "trajectory"}


@dataclass
class LogsReport:
    """What a logs command shows: the JSON ``summary``, the logs read, their warnings."""

    summary: dict[str, Any]
    logs: list[FlightLog]
    warnings: list[str] = field(default_factory=list)
    comparison: Comparison | None = None

    def problem(self) -> LogTruncatedError | None:
        """The error to end with when a log was truncated or corrupt (exit 3), else None."""
        bad = [lg.path for lg in self.logs if not lg.complete]
        if not bad:
            return None
        return LogTruncatedError(f"{', '.join(bad)}: truncated or corrupt; results cover the "
                                 "recovered part only")


def _identity(log: FlightLog) -> dict[str, str | None]:
    return {k: (log.info.get(m) or None) for k, m in IDENTITY.items()}


def _series(log: FlightLog, label: str) -> FlightSeries:
    return FlightSeries(label=label, t=log.state.t, pos=log.state.pos, ref_t=log.reference.t,
                        ref_pos=log.reference.pos, events=[(e.t, e.phase) for e in log.events],
                        kind_hint=log.info.get("trajectory") or None)


def _labels(paths: list[Path], drones: list[str | None]) -> list[str]:
    stems = [p.stem + (f":{d}" if d else "") for p, d in zip(paths, drones, strict=True)]
    return stems if len(set(stems)) == len(stems) else [
        str(p) + (f":{d}" if d else "") for p, d in zip(paths, drones, strict=True)]


def log_info(path: str | Path, drone: str | None = None) -> LogsReport:
    """Summary of one log: duration, channels and counts, metadata, attachments, events; of a
    fleet log, the whole file with its ``drones`` (or, with ``drone``, that drone's flight)."""
    log = read_flight(path, drone, fleet_overview=True)
    t0 = log.time_range[0]
    summary = {
        "path": log.path, "drones": log.drones, "drone": log.drone, "complete": log.complete,
        "file_size": log.file_size,
        "bytes_read": log.bytes_read, "duration_s": log.duration_s, "messages": log.message_count,
        "channels": [{"topic": c.topic, "schema": c.schema, "count": c.count} for c in log.channels],
        "metadata": log.metadata,
        "attachments": [{"name": n, "size": len(d)} for n, d in log.attachments.items()],
        "events": [{"t_s": e.t - t0, "phase": e.phase, "detail": e.detail} for e in log.events],
        "log_blocks": {n: list(b.columns) for n, b in log.log_blocks.items()},
        "warnings": log.warnings}
    return LogsReport(summary=summary, logs=[log], warnings=log.warnings)


def log_check(path: str | Path) -> LogsReport:
    """Integrity of one log: complete, or how much of it was recovered (a fleet log: the whole
    file, every drone's channels)."""
    log = read_flight(path, fleet_overview=True)
    summary = {"path": log.path, "ok": log.complete, "complete": log.complete,
               "file_size": log.file_size, "bytes_read": log.bytes_read,
               "corrupt_chunks": log.corrupt_chunks, "messages": log.message_count,
               "state_samples": len(log.state) or sum(
                   c.count for c in log.channels if c.schema == "cfrl.State"),
               "duration_s": log.duration_s, "drones": log.drones,
               "warnings": log.warnings}
    return LogsReport(summary=summary, logs=[log], warnings=log.warnings)


def log_export_csv(path: str | Path, out_dir: str | Path | None = None,
                   drone: str | None = None) -> LogsReport:
    """One cfclient-style CSV per raw log block, into ``out_dir`` (default: beside the log);
    of a fleet log, ``drone``'s blocks."""
    if out_dir is not None:
        check_folder(out_dir, "--out")
    log = read_flight(path, drone)
    out = Path(out_dir) if out_dir is not None else Path(log.path).parent
    files = export_csv(log, out)
    blocks = export_blocks(log)
    summary = {"path": log.path, "complete": log.complete,
               "files": [{"block": n, "path": str(f), "rows": len(blocks[n]),
                          "columns": list(blocks[n].columns)}
                         for n, f in zip(blocks, files, strict=True)],
               "warnings": log.warnings}
    return LogsReport(summary=summary, logs=[log], warnings=log.warnings)


def _same_files(paths: list[Path], drones: list[str | None]) -> list[str]:
    """A warning for each log given more than once (same file by inode, or same bytes): a
    flight ranked against itself says nothing."""
    import hashlib

    warnings: list[str] = []
    seen: dict[tuple[int, int, str] | str, Path] = {}
    for p, d in zip(paths, drones, strict=True):
        try:
            st = p.stat()
            # two drones of one fleet log are two flights
            key: tuple[int, int, str] | str = (st.st_dev, st.st_ino, d or "")
            digest = (hashlib.sha256(p.read_bytes()).hexdigest() + ":" + (d or "")) if p.is_file() else None
        except OSError:
            continue  # read_flight says what is wrong with it
        for k in (key, digest):
            if k is not None and k in seen:
                warnings.append(f"{p} is the same flight as {seen[k]}: it is compared with itself")
                break
        else:
            seen[key] = p
            if digest is not None:
                seen[digest] = p
    return warnings


def drone_per_log(paths: list[Path], drones: list[str] | None) -> list[str | None]:
    """The drone to read out of each log: none given, none; one, for every fleet log (a single
    drone's log is read as it is); one per log, in order, ``-`` for a single drone's log."""
    if not drones:
        return [None] * len(paths)
    if len(drones) == 1:
        return [drones[0] if fleet_drones(p) else None for p in paths]
    if len(drones) != len(paths):
        raise ConfigError(f"--drone: give one name for every fleet log, or one per log ({len(paths)}, "
                          f"'-' for a single drone's log), not {len(drones)}")
    return [None if d == "-" else d for d in drones]


def fleet_drones(path: Path) -> list[str]:
    """A fleet log's drones, [] for one drone's log (or a file read_flight will refuse)."""
    from cfrl.errors import LogFileError

    try:
        return read_flight(path, fleet_overview=True).drones
    except LogFileError:
        return []


def compare_logs(paths: list[str | Path], reference: str = "auto",
                 plot: str | Path | None = None, drones: list[str] | None = None) -> LogsReport:
    """Judge each flight against its own recorded reference, side by side, best first.
    ``drones``: which drone of a fleet log (:func:`drone_per_log`)."""
    if len(paths) < 2:
        raise ConfigError("compare-logs needs at least two log files")
    ps = [Path(p) for p in paths]
    check_output(plot, "--plot")
    which = drone_per_log(ps, drones)
    logs = [read_flight(p, d) for p, d in zip(ps, which, strict=True)]
    labels = _labels(ps, [lg.drone for lg in logs])
    comp = compare([_series(lg, lb) for lg, lb in zip(logs, labels, strict=True)], reference)
    warnings = _same_files(ps, [lg.drone for lg in logs])
    warnings += [w for lg in logs for w in lg.warnings] + [w for r in comp.results for w in r.warnings]
    rank = {i: n + 1 for n, i in enumerate(comp.ranking)}
    entries = []
    for i, (lg, r) in enumerate(zip(logs, comp.results, strict=True)):
        e: dict[str, Any] = {"path": lg.path, "drone": lg.drone, "label": r.label, "rank": rank[i],
                             "kind": r.kind,
                             "complete": lg.complete, **r.tracking.to_dict(),
                             "judged_s": r.duration_s, "samples": len(r.t), **_identity(lg)}
        if r.step is not None or r.step_axis is not None:
            e["step"] = {"axis": r.step_axis, "size_m": r.step_size_m,
                         **(r.step.to_dict() if r.step else {})}
        if r.hold is not None:
            e["hold_error_m"] = {"mean": r.hold.mean_m, "max": r.hold.max_m}
        entries.append(e)
    summary: dict[str, Any] = {"reference": reference, "logs": entries,
                               "best": logs[comp.ranking[0]].path, "warnings": warnings}
    if plot is not None:
        from cfrl.analysis.plots import plot_compare

        title = "compare-logs: " + " vs ".join(labels)
        write_with(Path(plot), lambda tmp: plot_compare(comp.results, tmp, title=title), "--plot")
        summary["plot"] = str(plot)
    return LogsReport(summary=summary, logs=logs, warnings=warnings, comparison=comp)
