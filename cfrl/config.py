"""Operator configuration: which drone to talk to and the flight limits.

The URI is chosen with this precedence: the ``--uri`` flag, then the ``CFRL_URI``
environment variable, then the ``uri`` key of the config file, then ``sim://`` (the
simulated Crazyflie, so every command works with no drone).

The config file is TOML, found at ``$CFRL_CONFIG`` when set, else ``./.cfrl/config.toml``,
else ``~/.config/cfrl/config.toml``; every key is optional::

    uri = "radio://0/80/2M/E7E7E7E7E7"

    [flight]
    min_battery_v = 3.7
    max_tilt_deg = 35
    geofence_min = [-1.5, -1.5, -0.1]
    geofence_max = [1.5, 1.5, 2.0]
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError

DEFAULT_URI = "sim://"
ENV_URI = "CFRL_URI"
ENV_CONFIG = "CFRL_CONFIG"


@dataclass(frozen=True)
class FlightLimits:
    """Safety limits every flight command enforces (SI units).

    ``min_battery_v``: preflight refuses below this resting voltage, V (a 1S LiPo at rest;
    3.7 V leaves a few minutes of flight on a Crazyflie 2.x).  ``max_tilt_deg``: roll or pitch
    beyond this stops the motors, degrees (the one non-SI field, because operators think in
    degrees; :attr:`max_tilt_rad` is what the code uses).  ``geofence_min``/``geofence_max``:
    the box the drone must stay in, m, world frame; leaving it lands.  ``link_timeout_s``: no
    telemetry for this long counts as a lost link, s.  ``converge_timeout_s``: how long
    preflight waits for the estimator to converge, s.  ``connect_timeout_s``: how long a
    connection (TOCs and parameter values) may take, s.
    """

    min_battery_v: float = 3.7
    max_tilt_deg: float = 35.0
    geofence_min: tuple[float, float, float] = (-1.5, -1.5, -0.2)
    geofence_max: tuple[float, float, float] = (1.5, 1.5, 2.0)
    link_timeout_s: float = 1.0
    converge_timeout_s: float = 5.0
    connect_timeout_s: float = 20.0

    @property
    def max_tilt_rad(self) -> float:
        """The tilt limit in radians."""
        return math.radians(self.max_tilt_deg)

    def __post_init__(self) -> None:
        """Check every limit is sensible on construction; raise :class:`ConfigError`."""
        if not 3.0 <= self.min_battery_v <= 4.3:
            raise ConfigError(f"min_battery_v must be in [3.0, 4.3] V, got {self.min_battery_v}")
        if not 5.0 <= self.max_tilt_deg <= 90.0:
            raise ConfigError(f"max_tilt_deg must be in [5, 90] degrees, got {self.max_tilt_deg}")
        lo, hi = self.geofence_min, self.geofence_max
        if len(lo) != 3 or len(hi) != 3 or any(not a < b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(f"geofence_min {lo} must be below geofence_max {hi} on every axis")
        for name in ("link_timeout_s", "converge_timeout_s", "connect_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive")


@dataclass(frozen=True)
class CfrlConfig:
    """What the config file holds: an optional default URI and the flight limits."""

    uri: str | None = None
    flight: FlightLimits = FlightLimits()
    source: str | None = None
    """The file it was read from, None for built-in defaults."""


def config_path() -> Path | None:
    """The config file in use, or None when there is none."""
    env = os.environ.get(ENV_CONFIG)
    if env:
        return Path(env)
    for cand in (Path(".cfrl") / "config.toml", Path.home() / ".config" / "cfrl" / "config.toml"):
        if cand.is_file():
            return cand
    return None


def _flight_from(table: Any, where: str) -> FlightLimits:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [flight] must be a table")
    known = {f.name for f in fields(FlightLimits)}
    changes: dict[str, Any] = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key flight.{key}; known: {', '.join(sorted(known))}")
        if key.startswith("geofence"):
            if not isinstance(value, list) or len(value) != 3:
                raise ConfigError(f"{where}: flight.{key} must be a list of three numbers (m)")
            value = tuple(float(v) for v in value)
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: flight.{key} must be a number")
        else:
            value = float(value)
        changes[key] = value
    return replace(FlightLimits(), **changes)


def load_config(path: Path | None = None) -> CfrlConfig:
    """Read the config file (``path`` or :func:`config_path`); defaults when there is none."""
    path = path if path is not None else config_path()
    if path is None:
        return CfrlConfig()
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    from cfrl.safeload import loads_toml, read_text

    doc = loads_toml(read_text(path, "a cfrl config file (TOML)"), path)
    unknown = set(doc) - {"uri", "flight"}
    if unknown:
        raise ConfigError(f"{path}: unknown keys {', '.join(sorted(unknown))} (known: uri, flight)")
    uri = doc.get("uri")
    if uri is not None and (not isinstance(uri, str) or not uri):
        raise ConfigError(f"{path}: uri must be a non-empty string")
    flight = _flight_from(doc.get("flight", {}), str(path))
    return CfrlConfig(uri=uri, flight=flight, source=str(path))


def resolve_uri(flag: str | None = None, config: CfrlConfig | None = None) -> str:
    """The URI to use: ``flag`` > ``$CFRL_URI`` > the config file's ``uri`` > ``sim://``."""
    if flag:
        return flag
    env = os.environ.get(ENV_URI)
    if env:
        return env
    cfg = config if config is not None else load_config()
    if cfg.uri:
        return cfg.uri
    return DEFAULT_URI
