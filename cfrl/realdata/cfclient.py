"""Parser for cfclient's CSV log folders.

cfclient's "log to file" writes one CSV per log configuration into a folder named after the
connection time (``logdata/<YYYYmmddTHH-MM-SS>/<block>-<YYYYmmddTHH-MM-SS>.csv``).  Each file
starts with a header ``Timestamp,group.var,…``; ``Timestamp`` is the drone's clock in ms and
values are in firmware units (``cfrl logs export --csv`` writes the same layout plus a
``host_time_s`` column, used as the clock when ``Timestamp`` is empty).  The blocks are
merged onto the timeline of the block that holds ``stateEstimate.x``: continuous signals
are interpolated linearly, setpoints and motor commands are held (they step).  The drone's
own estimate is the only position such a folder has, so it stands in for the truth.

Used: ``stateEstimate.x/y/z`` m (required), ``ctrltarget.x/y/z`` m (required; or
``posCtl.targetX/Y/Z``, what cfclient's own ``PID_tuning/Position.json`` logs, or
``setpoint.x/y/z`` m and ``setpoint.yaw`` deg, the setpoints the host streamed as
``cfrl logs export --csv`` writes them where the flight logged no controller setpoint) and
``ctrltarget.yaw`` (the yaw *rate* setpoint, deg/s: the firmware logs
``setpoint.attitudeRate.yaw`` there; the heading at rest is held as the yaw setpoint),
``stateEstimate.vx/vy/vz`` m/s (else differentiated),
``stateEstimate.qx/qy/qz/qw`` or ``stateEstimate.roll/pitch/yaw`` deg (legacy pitch sign),
``gyro.x/y/z`` deg/s, ``motor.m1..m4`` PWM, ``pm.vbat`` V.
"""

from __future__ import annotations

import csv
import hashlib
import io
import re
from datetime import datetime
from pathlib import Path

import numpy as np

from cfrl.errors import LogFileError
from cfrl.geometry import quat_from_rpy
from cfrl.realdata.flight import Attitude, RealFlight, SetpointStream, held_heading

FORMAT = "cfclient"
_STAMP = re.compile(r"^(?P<block>.+)-(?P<stamp>\d{8}T\d{2}-\d{2}-\d{2})$")
_STAMP_FMT = "%Y%m%dT%H-%M-%S"
_HELD_PREFIXES = ("ctrltarget.", "motor.", "setpoint.")
HOST_COLUMN = "host_time_s"
"""Host time, s since the UNIX epoch, that ``cfrl logs export --csv`` adds after the variables."""


def _flight_folder(path: Path) -> Path:
    """``path``, or its one flight folder when ``path`` is cfclient's ``logdata/`` root (or a
    ``logs export --csv --out`` folder) holding a single ``<stamp>/`` folder of CSVs."""
    if not path.is_dir() or _csv_files(path):
        return path
    subs = sorted(p for p in path.iterdir() if p.is_dir() and _csv_files(p))
    if len(subs) > 1:
        raise LogFileError(f"{path} holds {len(subs)} logged flights ({', '.join(p.name for p in subs[:3])}"
                           f"{', …' if len(subs) > 3 else ''}); give one of its folders")
    return subs[0] if subs else path


def looks_like(path: Path) -> bool:
    """True for a folder holding cfclient CSVs, or one CSV whose header starts ``Timestamp``."""
    try:
        path = _flight_folder(path)
    except LogFileError:
        return True  # cfclient's layout, several flights: read_cfclient says which
    files = _csv_files(path) if path.is_dir() else [path]
    for f in files:
        try:
            with f.open() as fh:
                if fh.readline().startswith("Timestamp,"):
                    return True
        except (OSError, UnicodeDecodeError):
            continue
    return False


def _csv_files(path: Path) -> list[Path]:
    return sorted(p for p in path.iterdir() if p.suffix.lower() == ".csv" and p.is_file())


def _block_name(path: Path) -> str:
    m = _STAMP.match(path.stem)
    return m.group("block") if m else path.stem


def _floats(text: str) -> float:
    return float(text) if text.strip() else float("nan")


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray | None, dict[str, np.ndarray], bytes]:
    """(Timestamp ms, host_time_s or None, {group.var: values}, the file's bytes)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LogFileError(f"cannot read {path}: {exc.strerror or exc}") from exc
    # The csv module, not str.split: quoted fields and CRLF/LF line ends read as any CSV reader does.
    try:
        table_rows = [r for r in csv.reader(io.StringIO(data.decode("utf-8", errors="replace"), newline=""))
                      if any(c.strip() for c in r)]
    except csv.Error as exc:  # a field longer than the csv module's limit, a stray NUL
        raise LogFileError(f"{path}: not a cfclient log file ({exc})") from None
    if not table_rows or not table_rows[0] or table_rows[0][0].strip() != "Timestamp":
        raise LogFileError(f"{path}: not a cfclient log file (no 'Timestamp,' header)")
    names = [h.strip() for h in table_rows[0]]
    rows = table_rows[1:]
    if any(len(r) != len(names) for r in rows):
        raise LogFileError(f"{path}: a row does not have the {len(names)} columns of the header")
    try:
        table = np.array([[_floats(c) for c in r] for r in rows], dtype=float).reshape(-1, len(names))
    except ValueError as exc:
        raise LogFileError(f"{path}: malformed row ({exc})") from exc
    host = table[:, names.index(HOST_COLUMN)] if HOST_COLUMN in names else None
    cols = {n: table[:, i] for i, n in enumerate(names) if i > 0 and "." in n}
    return table[:, 0], host, cols, data


def _start_unix(folder: Path, files: list[Path]) -> tuple[float, str]:
    # cfclient names the folder after the connection time in the client's local time zone
    m = re.fullmatch(r"\d{8}T\d{2}-\d{2}-\d{2}", folder.name)
    if m:
        return datetime.strptime(folder.name, _STAMP_FMT).timestamp(), "folder name (local time)"
    return min(f.stat().st_mtime for f in files), "file modification time"


def read_cfclient(path: str | Path) -> RealFlight:
    """Read a cfclient log folder (or a single cfclient CSV) as one flight."""
    path = Path(path)
    if not path.exists():
        raise LogFileError(f"{path} does not exist")
    path = _flight_folder(path)
    files = _csv_files(path) if path.is_dir() else [path]
    if not files:
        raise LogFileError(f"{path}: no CSV files")
    read = [(f, *_read_csv(f)) for f in files]
    digest = hashlib.sha256()
    for *_, data in read:
        digest.update(data)
    # the drone's clock when every file has it, else the host clock of a cfrl export
    onboard = all(np.all(np.isfinite(ts)) for _, ts, _, _, _ in read)
    if not onboard and not all(h is not None and np.all(np.isfinite(h)) for _, _, h, _, _ in read):
        raise LogFileError(f"{path}: some rows have no Timestamp and no {HOST_COLUMN} to time them")
    blocks: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    for f, ts, host, cols, _ in read:
        clock = ts if onboard else host * 1000.0  # type: ignore[operator]
        if len(clock) and np.any(np.diff(clock) < 0):
            raise LogFileError(f"{f}: time goes backwards")
        blocks[_block_name(f)] = (clock, cols)
    variables: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for ts, cols in blocks.values():
        for name, v in cols.items():
            variables.setdefault(name, (ts, v))
    for a in "xyz":
        # cfclient's shipped PID_tuning/Position.json logs the position controller's target as
        # posCtl.targetX/Y/Z (m): the same setpoint as ctrltarget.x/y/z in position mode.
        alias = f"posCtl.target{a.upper()}"
        if f"ctrltarget.{a}" not in variables and alias in variables:
            variables[f"ctrltarget.{a}"] = variables[alias]
    # A cfrl export of a flight that logged no controller setpoint: the host's streamed ones.
    host_sp = all(f"ctrltarget.{a}" not in variables and f"setpoint.{a}" in variables for a in "xyz")
    if host_sp:
        for a in "xyz":
            variables[f"ctrltarget.{a}"] = variables[f"setpoint.{a}"]
    for need in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z",
                 "ctrltarget.x", "ctrltarget.y", "ctrltarget.z"):
        if need not in variables or len(variables[need][0]) == 0:
            raise LogFileError(f"{path}: no samples of {need} in any log file; cfrl needs the state "
                               "estimate and the controller's setpoint (ctrltarget.*, "
                               "posCtl.target* or setpoint.*) to use a flight")
    base_ts = variables["stateEstimate.x"][0]
    keep = np.concatenate([[True], np.diff(base_ts) > 0])  # duplicate timestamps add nothing
    base_ts = base_ts[keep]
    if len(base_ts) < 2:
        raise LogFileError(f"{path}: fewer than two state samples")
    t = (base_ts - base_ts[0]) / 1000.0

    def on_grid(name: str) -> np.ndarray:
        ts, v = variables[name]
        if ts is variables["stateEstimate.x"][0]:
            return v[keep]
        if name.startswith(_HELD_PREFIXES):
            i = np.clip(np.searchsorted(ts, base_ts, side="right") - 1, 0, len(ts) - 1)
            held = v[i]
            return np.where(base_ts < ts[0], 0.0, held)  # nothing commanded before its first sample
        return np.interp(base_ts, ts, v)

    raw = {name: on_grid(name) for name in variables if len(variables[name][0])}
    pos = np.stack([raw[f"stateEstimate.{a}"] for a in "xyz"], axis=1)
    if all(f"stateEstimate.v{a}" in raw for a in "xyz"):
        vel = np.stack([raw[f"stateEstimate.v{a}"] for a in "xyz"], axis=1)
    else:
        vel = np.gradient(pos, t, axis=0)
    if all(f"stateEstimate.q{a}" in raw for a in "xyzw"):
        quat = np.stack([raw[f"stateEstimate.q{a}"] for a in "xyzw"], axis=1)
    elif all(f"stateEstimate.{a}" in raw for a in ("roll", "pitch", "yaw")):
        # the firmware's stateEstimate.pitch has the legacy sign (+ nose up)
        rpy = np.radians(np.stack([raw["stateEstimate.roll"], -raw["stateEstimate.pitch"],
                                   raw["stateEstimate.yaw"]], axis=1))
        quat = quat_from_rpy(rpy)
    else:
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    sp_pos = np.stack([raw[f"ctrltarget.{a}"] for a in "xyz"], axis=1)
    yaw_rate = np.radians(raw.get("ctrltarget.yaw", np.zeros(len(t))))  # attitudeRate.yaw
    motors = np.stack([raw[f"motor.m{i}"] for i in range(1, 5)], axis=1) \
        if all(f"motor.m{i}" in raw for i in range(1, 5)) else None
    active = np.any(sp_pos != 0.0, axis=1) | (yaw_rate != 0.0)
    if motors is not None:
        active |= np.any(motors > 0.0, axis=1)
    heading = held_heading(quat, active)
    if host_sp and "setpoint.yaw" in raw:  # the host sent the heading itself
        heading = np.where(active, np.radians(raw["setpoint.yaw"]), 0.0)
    gyro = np.radians(np.stack([raw[f"gyro.{a}"] for a in "xyz"], axis=1)) \
        if all(f"gyro.{a}" in raw for a in "xyz") else None
    folder = path if path.is_dir() else path.parent
    if onboard:
        start, start_from = _start_unix(folder, files)
    else:
        start, start_from = float(base_ts[0]) / 1000.0, HOST_COLUMN
    est = Attitude(pos=pos, vel=vel, quat=quat)
    return RealFlight(
        name=folder.name if path.is_dir() else path.stem, fmt=FORMAT, source=str(path),
        sha256=digest.hexdigest(), t=t, start_unix=start, truth=est, truth_source="estimate",
        setpoint=SetpointStream(t=t, pos=sp_pos, yaw=heading, active=active,
                                yaw_rate=yaw_rate), estimate=est,
        gyro=gyro, motors=motors, vbat=raw.get("pm.vbat"), raw=raw,
        metadata={"blocks": sorted(blocks), "start_time_from": start_from},
        onboard_ms=base_ts.copy() if onboard else None)
