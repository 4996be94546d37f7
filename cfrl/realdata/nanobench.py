"""Parser for NanoBench flights (one CSV per flight plus a ``*_metadata.yaml`` beside it).

NanoBench (Ullah & Baca, BSD-3-Clause) aligns every stream of a Crazyflie 2.1 flight onto the
Vicon timeline at 100 Hz.  Units as found in the files (see the shared README): Vicon
position m, quaternion x, y, z, w, Euler angles in **radians** (the upstream README says
degrees; the values are radians), velocity m/s; onboard gyro rad/s, accelerometer g, motor PWM
counts, ``stateEstimate`` position m, velocity m/s, attitude **degrees** with the firmware's
legacy pitch sign, setpoint (``ctrltarget``) position m, battery V.  ``sp_ctrltarget_yaw`` is
the firmware's ``ctrltarget.yaw``, which logs ``setpoint.attitudeRate.yaw``: a yaw *rate* in
deg/s (non-zero only during take-off and landing), not the yaw angle the shared README
suggests; the absolute yaw setpoint is not in the file, so the heading at rest is held
(:func:`cfrl.realdata.flight.held_heading`).  Degrees become radians here.
"""

from __future__ import annotations

import csv
import hashlib
import io
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cfrl.errors import LogFileError
from cfrl.realdata.flight import Attitude, RealFlight, SetpointStream, held_heading

FORMAT = "nanobench"

_TRUTH = ("t", "px", "py", "pz", "qx", "qy", "qz", "qw", "vx", "vy", "vz")
_SETPOINT = ("sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z", "sp_ctrltarget_yaw")
REQUIRED = _TRUTH + _SETPOINT
"""Columns a NanoBench file must have for cfrl to use it."""

# dataset column -> (firmware log name, factor from the file's unit to the firmware's unit)
_RAW: dict[str, tuple[str, float]] = {
    **{f"est_stateEstimate_{a}": (f"stateEstimate.{a}", 1.0) for a in ("x", "y", "z", "vx", "vy", "vz")},
    **{f"att_stateEstimate_{a}": (f"stateEstimate.{a}", 1.0)
       for a in ("roll", "pitch", "yaw", "qx", "qy", "qz", "qw")},
    # the file has the gyro in rad/s; the firmware logs gyro.* in deg/s
    **{f"imu_gyro_{a}": (f"gyro.{a}", float(np.degrees(1.0))) for a in "xyz"},
    **{f"imu_acc_{a}": (f"acc.{a}", 1.0) for a in "xyz"},
    **{f"motor_motor_m{i}": (f"motor.m{i}", 1.0) for i in range(1, 5)},
    **{f"sp_ctrltarget_{a}": (f"ctrltarget.{a}", 1.0) for a in ("x", "y", "z", "yaw")},
    **{f"pid_controller_{a}": (f"controller.{a}", 1.0) for a in ("roll", "pitch", "yaw", "cmd_thrust")},
    "pwr_pm_vbat": ("pm.vbat", 1.0),
}


def looks_like(path: Path) -> bool:
    """True when ``path`` is a CSV whose header has NanoBench's time, Vicon and setpoint columns."""
    if not path.is_file():
        return False
    try:
        with path.open(newline="") as fh:
            header = [h.strip() for h in next(csv.reader(fh), [])]
    except (OSError, UnicodeDecodeError, csv.Error):  # csv.Error: e.g. a field over its 128 KiB limit
        return False
    return all(c in header for c in REQUIRED)


def metadata_path(csv_path: Path) -> Path:
    """Where NanoBench keeps a flight's metadata: ``<stem>_metadata.yaml`` beside the CSV."""
    return csv_path.with_name(f"{csv_path.stem}_metadata.yaml")


def _read_metadata(csv_path: Path) -> dict[str, Any]:
    meta_file = metadata_path(csv_path)
    if not meta_file.is_file():
        return {}
    try:
        doc = yaml.safe_load(meta_file.read_text())
    except yaml.YAMLError as exc:
        raise LogFileError(f"{meta_file}: not valid YAML ({exc})") from exc
    if not isinstance(doc, dict):
        raise LogFileError(f"{meta_file}: expected a mapping of metadata")
    return doc


def controller_hint(path: Path) -> str:
    """The controller a NanoBench flight was most likely flown with.

    The metadata do not say; upstream marks Mellinger flights with ``_mell`` in the name or
    keeps them under ``mellinger_*/``, so anything else is taken as the firmware PID.
    """
    text = str(path).lower()
    return "mellinger" if "_mell" in text or "mellinger" in text else "pid"


def read_nanobench(path: str | Path) -> RealFlight:
    """Read one NanoBench flight CSV (and its metadata YAML when present)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LogFileError(f"cannot read {path}: {exc.strerror or exc}") from exc
    # The csv module, not str.split: quoted fields and CRLF/LF line ends read as any CSV reader does.
    try:
        rows = [r for r in csv.reader(io.StringIO(data.decode("utf-8", errors="replace"), newline="")) if r]
    except csv.Error as exc:  # a field longer than the csv module's limit, a stray NUL
        raise LogFileError(f"{path}: not a NanoBench flight CSV ({exc})") from None
    if not rows:
        raise LogFileError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise LogFileError(f"{path}: not a NanoBench flight, missing columns {', '.join(missing)}")
    if any(len(r) != len(header) for r in rows[1:]):
        raise LogFileError(f"{path}: needs at least two rows of {len(header)} columns")
    try:
        table = np.array([[float(c) for c in r] for r in rows[1:]], dtype=float).reshape(-1, len(header))
    except ValueError as exc:
        raise LogFileError(f"{path}: malformed NanoBench row ({exc})") from exc
    if table.shape[0] < 2 or table.shape[1] != len(header):
        raise LogFileError(f"{path}: needs at least two rows of {len(header)} columns")
    if not np.all(np.isfinite(table)):
        raise LogFileError(f"{path}: has NaN or infinite values")
    col = {name: table[:, i] for i, name in enumerate(header)}
    unix = col["t"]
    if np.any(np.diff(unix) <= 0):
        raise LogFileError(f"{path}: time column t is not strictly increasing")
    t = unix - unix[0]

    truth = Attitude(pos=_stack(col, "px", "py", "pz"), vel=_stack(col, "vx", "vy", "vz"),
                     quat=_unit(_stack(col, "qx", "qy", "qz", "qw")))
    sp_pos = _stack(col, "sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z")
    yaw_rate = np.radians(col["sp_ctrltarget_yaw"])  # setpoint.attitudeRate.yaw, deg/s
    motors = _stack(col, *(f"motor_motor_m{i}" for i in range(1, 5))) \
        if all(f"motor_motor_m{i}" in col for i in range(1, 5)) else None
    # No setpoint reaches the log while the drone stands idle: the firmware's ctrltarget is all
    # zeros then.  Motors that still turn mean the controller is running on a setpoint.
    active = np.any(sp_pos != 0.0, axis=1) | (yaw_rate != 0.0)
    if motors is not None:
        active |= np.any(motors > 0.0, axis=1)
    setpoint = SetpointStream(t=t, pos=sp_pos, yaw=held_heading(truth.quat, active), active=active,
                              yaw_rate=yaw_rate)

    estimate = None
    est_cols = [f"est_stateEstimate_{a}" for a in ("x", "y", "z", "vx", "vy", "vz")]
    q_cols = [f"att_stateEstimate_{a}" for a in ("qx", "qy", "qz", "qw")]
    if all(c in col for c in est_cols + q_cols):
        estimate = Attitude(pos=_stack(col, *est_cols[:3]), vel=_stack(col, *est_cols[3:]),
                            quat=_unit(_stack(col, *q_cols)))
    gyro = _stack(col, "imu_gyro_x", "imu_gyro_y", "imu_gyro_z") \
        if all(f"imu_gyro_{a}" in col for a in "xyz") else None
    raw = {fw: col[c] * k for c, (fw, k) in _RAW.items() if c in col}
    meta = _read_metadata(path)
    meta.setdefault("controller_hint", controller_hint(path))
    return RealFlight(
        name=path.stem, fmt=FORMAT, source=str(path), sha256=hashlib.sha256(data).hexdigest(),
        t=t, start_unix=float(unix[0]), truth=truth, truth_source="vicon", setpoint=setpoint,
        estimate=estimate, gyro=gyro, motors=motors, vbat=col.get("pwr_pm_vbat"), raw=raw,
        metadata=meta)


def _stack(col: dict[str, np.ndarray], *names: str) -> np.ndarray:
    return np.stack([col[n] for n in names], axis=1)


def _unit(q: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(q, axis=1, keepdims=True)
    if np.any(n < 0.5):
        raise LogFileError("a quaternion in the file is far from unit length")
    return q / n
