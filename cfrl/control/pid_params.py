"""Every tunable of the firmware's cascaded PID controller, with the CF2.x defaults.

Names, types and defaults are those of the firmware's parameter groups ``pid_attitude``,
``pid_rate`` (``attitude_pid_controller.c``), ``velCtlPid`` and ``posCtlPid``
(``position_controller_pid.c``), with the values of ``platform_defaults_cf2.h`` and
``platform_defaults.h`` (a build without ``CONFIG_CONTROLLER_PID_IMPROVED_BARO_Z_HOLD``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from cfrl.control.pid_core import PidGains
from cfrl.errors import ConfigError

ATTITUDE_RATE_HZ = 500
"""``ATTITUDE_RATE``: attitude and rate loops, and the rate their D filters sample at."""
POSITION_RATE_HZ = 100
"""``POSITION_RATE``: position and velocity loops."""


def _g(kp: float, ki: float, kd: float, kff: float = 0.0) -> Any:
    """A dataclass field holding fresh gains (each instance its own, mutable)."""
    return field(default_factory=lambda: PidGains(kp, ki, kd, kff))


@dataclass
class PidParams:
    """The PID controller's parameters, firmware defaults for a CF2.x.

    Units: attitude loop deg/s of rate per deg of error (kp; ki per deg·s, kd per deg/s);
    rate loop int16 command units per deg/s; position loop m/s per m; x/y velocity loop deg of
    tilt per m/s; z velocity loop thrust/1000 (PWM counts) per m/s.  ``thrust_base`` and
    ``thrust_min`` are PWM counts, limits deg and m/s, cut-offs Hz, ``yaw_max_delta`` deg
    (0 = off), filter enables 0/1.
    """

    roll: PidGains = _g(6.0, 3.0, 0.0)
    pitch: PidGains = _g(6.0, 3.0, 0.0)
    yaw: PidGains = _g(6.0, 1.0, 0.35)
    yaw_max_delta: float = 0.0
    att_filt_enable: int = 0
    att_filt_cutoff: float = 15.0
    roll_rate: PidGains = _g(250.0, 500.0, 2.5)
    pitch_rate: PidGains = _g(250.0, 500.0, 2.5)
    yaw_rate: PidGains = _g(120.0, 16.7, 0.0)
    rate_filt_enable: int = 0
    omx_filt_cutoff: float = 30.0
    omy_filt_cutoff: float = 30.0
    omz_filt_cutoff: float = 30.0
    vel_x: PidGains = _g(25.0, 1.0, 0.0)
    vel_y: PidGains = _g(25.0, 1.0, 0.0)
    vel_z: PidGains = _g(25.0, 15.0, 0.0)
    pos_x: PidGains = _g(2.0, 0.0, 0.0)
    pos_y: PidGains = _g(2.0, 0.0, 0.0)
    pos_z: PidGains = _g(2.0, 0.5, 0.0)
    thrust_base: int = 36000
    thrust_min: int = 20000
    r_limit: float = 20.0
    p_limit: float = 20.0
    x_vel_max: float = 1.0
    y_vel_max: float = 1.0
    z_vel_max: float = 1.0


def _table() -> dict[str, tuple[str, str | None, str]]:
    """Firmware name → (field, gain attribute or None, firmware type)."""
    t: dict[str, tuple[str, str | None, str]] = {}
    gains = ("kp", "ki", "kd", "kff")
    for axis in ("roll", "pitch", "yaw"):
        for k in gains:
            t[f"pid_attitude.{axis}_{k}"] = (axis, k, "float")
    t["pid_attitude.yawMaxDelta"] = ("yaw_max_delta", None, "float")
    t["pid_attitude.attFiltEn"] = ("att_filt_enable", None, "int8")
    t["pid_attitude.attFiltCut"] = ("att_filt_cutoff", None, "float")
    for axis in ("roll", "pitch", "yaw"):
        for k in gains:
            t[f"pid_rate.{axis}_{k}"] = (f"{axis}_rate", k, "float")
    t["pid_rate.rateFiltEn"] = ("rate_filt_enable", None, "int8")
    for a in "xyz":
        t[f"pid_rate.om{a}FiltCut"] = (f"om{a}_filt_cutoff", None, "float")
    # the firmware spells the feed-forward gain vxKFF in velCtlPid but xKff in posCtlPid
    for a in "xyz":
        for k, name in zip(gains, ("Kp", "Ki", "Kd", "KFF"), strict=True):
            t[f"velCtlPid.v{a}{name}"] = (f"vel_{a}", k, "float")
    for a in "xyz":
        for k, name in zip(gains, ("Kp", "Ki", "Kd", "Kff"), strict=True):
            t[f"posCtlPid.{a}{name}"] = (f"pos_{a}", k, "float")
    t["posCtlPid.thrustBase"] = ("thrust_base", None, "uint16")
    t["posCtlPid.thrustMin"] = ("thrust_min", None, "uint16")
    t["posCtlPid.rLimit"] = ("r_limit", None, "float")
    t["posCtlPid.pLimit"] = ("p_limit", None, "float")
    for a in "xyz":
        t[f"posCtlPid.{a}VelMax"] = (f"{a}_vel_max", None, "float")
    return t


PARAM_TABLE = _table()
"""Every firmware parameter name of the PID controller, in firmware TOC order."""

_INT_RANGES = {"int8": (-128, 127), "uint8": (0, 255), "uint16": (0, 65535)}
_CUTOFF_SAMPLE_HZ = {
    "att_filt_cutoff": ATTITUDE_RATE_HZ,
    "omx_filt_cutoff": ATTITUDE_RATE_HZ,
    "omy_filt_cutoff": ATTITUDE_RATE_HZ,
    "omz_filt_cutoff": ATTITUDE_RATE_HZ,
}


def get_param(p: PidParams, name: str) -> float:
    """Value of firmware parameter ``name`` (ConfigError if unknown)."""
    fld, sub, _ = _lookup(name)
    v = getattr(p, fld)
    return float(getattr(v, sub) if sub else v)


def set_param(p: PidParams, name: str, value: float) -> None:
    """Set firmware parameter ``name``; ConfigError for an unknown name or a bad value.

    Integer parameters take integral values within their C type's range; floats must be
    finite; a filter cut-off must lie strictly between 0 and half its loop's rate (the
    Butterworth design is undefined outside).
    """
    fld, sub, typ = _lookup(name)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name}: {value!r} is not finite")
    if typ in _INT_RANGES:
        lo, hi = _INT_RANGES[typ]
        if v != int(v) or not lo <= v <= hi:
            raise ConfigError(f"{name}: {value!r} is not a {typ} (integer {lo}..{hi})")
        stored: float | int = int(v)
    else:
        stored = v
    if fld in _CUTOFF_SAMPLE_HZ and not 0.0 < v < _CUTOFF_SAMPLE_HZ[fld] / 2.0:
        raise ConfigError(f"{name}: {value!r} Hz must be in (0, {_CUTOFF_SAMPLE_HZ[fld] / 2.0:g}) Hz")
    if sub:
        setattr(getattr(p, fld), sub, stored)
    else:
        setattr(p, fld, stored)


def _lookup(name: str) -> tuple[str, str | None, str]:
    try:
        return PARAM_TABLE[name]
    except KeyError:
        group = name.split(".", 1)[0]
        near = sorted(n for n in PARAM_TABLE if n.startswith(group + "."))
        hint = f"; {group} has {', '.join(near)}" if near else \
            "; groups are pid_attitude, pid_rate, velCtlPid, posCtlPid"
        raise ConfigError(f"unknown PID parameter {name!r}{hint}") from None
