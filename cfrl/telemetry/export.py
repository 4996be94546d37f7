"""Export the raw log blocks of a flight log as CSV, one file per block, as cfclient writes them.

cfclient's "log to file" writes ``logdata/<stamp>/<block>-<stamp>.csv`` (``<stamp>`` the
connection time, local, ``%Y%m%dT%H-%M-%S``), LF line ends, a ``Timestamp`` column (the drone's
ms clock, an integer) then one ``group.var`` column per variable.  These files keep that layout
and add ``host_time_s`` (s since the UNIX epoch) at the end.  ``Timestamp`` is always there: a
log without the drone's clock (an imported NanoBench flight, a simulated trace) gets the ms since
its first sample on the host clock.  Values are written so that reading them back gives the same
floats; :func:`cfrl.realdata.cfclient.read_cfclient` reads the folder back.

A flight is only usable with the setpoint it flew to, and cfrl's own log blocks do not log
the controller's (``ctrltarget.*``): where no block does, the setpoints the host streamed
(``/cf/setpoint``) and the goals of its high-level commands (``/cf/hl_command``: take-off and
landing above the estimated position at the command, ``go_to``'s point) are written too, as
``host_setpoint-<stamp>.csv`` with ``setpoint.x``, ``setpoint.y``, ``setpoint.z`` m and
``setpoint.yaw`` deg (firmware units; a ``stop`` as zeros, the firmware's "no setpoint").
These are what the host asked for, each held until the next (the planner's smooth path
between a take-off's start and goal is not reconstructed), not a firmware log variable;
their ``Timestamp`` is the send time on the drone's clock, mapped as
:func:`cfrl.flight.units.host_times` maps the other way (the smallest host-minus-drone time
of the log's samples near it), so all files share one clock.
"""

from __future__ import annotations

import csv
import math
from datetime import datetime
from pathlib import Path

import numpy as np

from cfrl.errors import LogFileError
from cfrl.telemetry.flightlog import FlightLog, LogBlockSeries

SETPOINT_BLOCK = "host_setpoint"
SETPOINT_COLUMNS = ("setpoint.x", "setpoint.y", "setpoint.z", "setpoint.yaw")
LOGGED_SETPOINTS = ("ctrltarget.x", "posCtl.targetX")
"""A block with one of these logs the controller's setpoint: no host setpoints are added."""


def _cell(v: float) -> str:
    v = float(v)
    if math.isfinite(v) and v.is_integer() and abs(v) < 2**53:
        return str(int(v))  # counters and PWM read as integers, as cfclient writes them
    return repr(v)  # shortest text that parses back to the same float (nan/inf included)


STAMP_FORMAT = "%Y%m%dT%H-%M-%S"


def host_setpoints(log: FlightLog) -> LogBlockSeries | None:
    """The streamed position setpoints as a block (see the module docstring), or None when
    the log has none or a raw block already logs the controller's setpoint."""
    blocks = log.log_blocks
    if SETPOINT_BLOCK in blocks or any(n in b.columns for b in blocks.values() for n in LOGGED_SETPOINTS):
        return None
    rows: list[tuple[float, list[float]]] = []
    for sp in log.setpoints:
        d = sp.data
        if all(k in d for k in "xyz"):
            rows.append((sp.t, [float(d["x"]), float(d["y"]), float(d["z"]),
                                math.degrees(float(d.get("yaw", 0.0)))]))
        elif sp.kind == "stop":
            rows.append((sp.t, [0.0, 0.0, 0.0, 0.0]))
    rows += _hl_goals(log)
    if not rows:
        return None
    rows.sort(key=lambda r: r[0])
    t = np.array([r[0] for r in rows])
    vals = np.array([r[1] for r in rows])
    clocked = [b for b in blocks.values() if len(b) and np.all(np.isfinite(b.onboard_ms))]
    if clocked:
        onboard = _drone_ms(t, max(clocked, key=len))
    else:
        onboard = np.full(len(t), np.nan)
    return LogBlockSeries(SETPOINT_BLOCK, t, onboard,
                          {name: vals[:, j] for j, name in enumerate(SETPOINT_COLUMNS)})


CLOCK_WINDOW_S = 0.5
"""Half-width of the window of samples whose smallest host-minus-drone time maps a host time."""


def _drone_ms(t: np.ndarray, block: LogBlockSeries) -> np.ndarray:
    """Host times ``t`` (s) on the drone's clock (ms): host receive time = drone time + offset
    + link delay, and the smallest difference over the block's samples within
    :data:`CLOCK_WINDOW_S` of each time is the offset plus the shortest delay
    (:func:`cfrl.flight.units.host_times`, taken locally: a simulated drone that fell behind
    real time, or a drifting clock, moves the offset).  Non-decreasing, as a file's
    ``Timestamp`` must be."""
    order = np.argsort(block.t, kind="stable")
    host = block.t[order]
    diff = host - block.onboard_ms[order] / 1000.0
    lo = np.searchsorted(host, t - CLOCK_WINDOW_S, side="left")
    hi = np.searchsorted(host, t + CLOCK_WINDOW_S, side="right")
    near = np.clip(np.searchsorted(host, t), 0, len(host) - 1)
    offset = np.array([diff[a:b].min() if b > a else diff[n] for a, b, n in zip(lo, hi, near, strict=True)])
    return np.maximum.accumulate(np.rint((t - offset) * 1000.0))


def _hl_goals(log: FlightLog) -> list[tuple[float, list[float]]]:
    """(host time, [x, y, z m, yaw deg]) of each high-level command's goal; take-off and
    landing go straight up or down from the estimated position at the command."""
    st = log.state
    out: list[tuple[float, list[float]]] = []
    for c in log.hl_commands:
        d = c.data
        yaw = math.degrees(float(d.get("yaw", 0.0) or 0.0))
        if c.kind == "stop":
            out.append((c.t, [0.0, 0.0, 0.0, 0.0]))
            continue
        i = int(np.searchsorted(st.t, c.t, side="right")) - 1
        here = st.pos[max(i, 0)] if len(st) else None
        if c.kind in ("takeoff", "land") and here is not None and "height" in d:
            out.append((c.t, [float(here[0]), float(here[1]), float(d["height"]), yaw]))
        elif c.kind == "go_to" and all(k in d for k in "xyz"):
            goal = np.array([float(d[k]) for k in "xyz"])
            if d.get("relative"):
                if here is None:
                    continue
                goal = goal + here
            out.append((c.t, [*map(float, goal), yaw]))
    return out


def export_blocks(log: FlightLog) -> dict[str, LogBlockSeries]:
    """What :func:`export_csv` writes, one file each: the raw blocks, then the host setpoints
    where no block logs the controller's (:func:`host_setpoints`)."""
    sp = host_setpoints(log)
    return {**log.log_blocks, **({sp.name: sp} if sp is not None else {})}


def export_csv(log: FlightLog, out_dir: str | Path) -> list[Path]:
    """Write ``<out_dir>/<stamp>/<block>-<stamp>.csv`` for every block of
    :func:`export_blocks` (cfclient's naming, ``<stamp>`` the flight's first sample in local
    time); return the paths."""
    if not log.log_blocks:
        raise LogFileError(f"{log.path} has no raw log blocks to export")
    blocks = export_blocks(log)
    t0 = min(float(b.t[0]) for b in blocks.values() if len(b))
    stamp = datetime.fromtimestamp(t0).strftime(STAMP_FORMAT)  # local time, as cfclient names it
    out = Path(out_dir) / stamp
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"cannot create {out}: {exc.strerror or exc}") from exc
    written = []
    for name, block in blocks.items():
        path = out / f"{name}-{stamp}.csv"
        onboard = bool(len(block)) and bool(np.all(np.isfinite(block.onboard_ms)))
        # The drone's clock where the log has it, else ms since the flight's first sample.
        ms = block.onboard_ms if onboard else np.rint((block.t - t0) * 1000.0)
        try:
            with open(path, "w", newline="") as f:
                w = csv.writer(f, lineterminator="\n")  # cfclient writes LF
                w.writerow(["Timestamp", *block.columns, "host_time_s"])
                cols = list(block.columns.values())
                for i in range(len(block)):
                    w.writerow([str(int(ms[i])), *(_cell(c[i]) for c in cols), repr(float(block.t[i]))])
        except OSError as exc:
            raise LogFileError(f"cannot write {path}: {exc.strerror or exc}") from exc
        written.append(path)
    return written
