"""Export the raw log blocks of a flight log as CSV, one file per block, like cfclient's.

cfclient writes ``Timestamp`` (the drone's ms clock) then one ``group.var`` column per variable;
these files keep that and add ``host_time_s`` (s since the UNIX epoch) at the end.  Values are
written so that reading them back gives the same floats.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from cfrl.errors import LogFileError
from cfrl.telemetry.flightlog import FlightLog


def _cell(v: float) -> str:
    v = float(v)
    if math.isfinite(v) and v.is_integer() and abs(v) < 2**53:
        return str(int(v))  # counters and PWM read as integers, as cfclient writes them
    return repr(v)  # shortest text that parses back to the same float (nan/inf included)


def export_csv(log: FlightLog, out_dir: str | Path, stem: str | None = None) -> list[Path]:
    """Write ``<stem>-<block>.csv`` under ``out_dir`` for every log block; return the paths."""
    if not log.log_blocks:
        raise LogFileError(f"{log.path} has no raw log blocks to export")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"cannot create {out}: {exc.strerror or exc}") from exc
    stem = stem or Path(log.path).stem
    written = []
    for name, block in log.log_blocks.items():
        path = out / f"{stem}-{name}.csv"
        try:
            with open(path, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["Timestamp", *block.columns, "host_time_s"])
                cols = list(block.columns.values())
                for i in range(len(block)):
                    ms = block.onboard_ms[i]
                    w.writerow([str(int(ms)) if math.isfinite(ms) else "", *(_cell(c[i]) for c in cols),
                                repr(float(block.t[i]))])
        except OSError as exc:
            raise LogFileError(f"cannot write {path}: {exc.strerror or exc}") from exc
        written.append(path)
    return written
