"""Mellinger gain sets keyed by the firmware's ``ctrlMel.*`` parameter names.

Units are the firmware's: position gains act on metres and m/s and give newtons (per kg of
``mass``), attitude gains give the firmware's int16 torque units per radian (per rad/s for
``kw_*``).  ``mass`` is kg and ``massThrust`` converts newtons to PWM counts.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from cfrl.control import cfclient_yaml
from cfrl.errors import GainError

GROUP = "ctrlMel"


@dataclass(frozen=True)
class MellingerGains:
    """All ``ctrlMel`` parameters, defaults as in the Crazyflie firmware."""

    kp_xy: float = 0.4
    kd_xy: float = 0.2
    ki_xy: float = 0.05
    i_range_xy: float = 2.0
    kp_z: float = 1.25
    kd_z: float = 0.4
    ki_z: float = 0.05
    i_range_z: float = 0.4
    kR_xy: float = 70000.0
    kw_xy: float = 20000.0
    ki_m_xy: float = 0.0
    i_range_m_xy: float = 1.0
    kR_z: float = 60000.0
    kw_z: float = 12000.0
    ki_m_z: float = 500.0
    i_range_m_z: float = 1500.0
    kd_omega_rp: float = 200.0
    mass: float = 0.029
    massThrust: float = 132000.0

    def to_params(self) -> dict[str, float]:
        """The gains as firmware parameter names (``ctrlMel.kp_xy`` …) to values."""
        return {f"{GROUP}.{k}": float(v) for k, v in dataclasses.asdict(self).items()}

    def to_dict(self) -> dict[str, float]:
        """The gains by short name (``kp_xy`` …)."""
        return {k: float(v) for k, v in dataclasses.asdict(self).items()}

    def replace(self, **changes: float) -> MellingerGains:
        """A validated copy with some gains changed."""
        return validate(dataclasses.replace(self, **changes))

    def sha256(self) -> str:
        """Content hash of the values, stable across key order and formatting."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()


GAIN_NAMES: tuple[str, ...] = tuple(f.name for f in fields(MellingerGains))

# The twelve gains of the report's table (position kp/ki/kd, attitude kR/ki_m/kw, xy and z),
# in the order the tuning env's action sets them.
REPORT_GAIN_NAMES: tuple[str, ...] = (
    "kp_xy", "kp_z", "ki_xy", "ki_z", "kd_xy", "kd_z",
    "kR_xy", "kR_z", "ki_m_xy", "ki_m_z", "kw_xy", "kw_z",
)

# Inclusive bounds a value must lie in before it is flown.  They are wide enough for any
# sensible tuning and narrow enough to refuse a typo (an extra zero, a sign).
BOUNDS: dict[str, tuple[float, float]] = {
    "kp_xy": (0.0, 5.0),
    "kd_xy": (0.0, 5.0),
    "ki_xy": (0.0, 5.0),
    "i_range_xy": (0.0, 10.0),
    "kp_z": (0.0, 10.0),
    "kd_z": (0.0, 5.0),
    "ki_z": (0.0, 5.0),
    "i_range_z": (0.0, 5.0),
    "kR_xy": (0.0, 500000.0),
    "kw_xy": (0.0, 200000.0),
    "ki_m_xy": (0.0, 50000.0),
    "i_range_m_xy": (0.0, 100.0),
    "kR_z": (0.0, 500000.0),
    "kw_z": (0.0, 200000.0),
    "ki_m_z": (0.0, 50000.0),
    "i_range_m_z": (0.0, 10000.0),
    "kd_omega_rp": (0.0, 5000.0),
    "mass": (0.01, 0.1),
    "massThrust": (10000.0, 500000.0),
}

FIRMWARE_DEFAULTS = MellingerGains()
# The report's "Default" row: as the firmware but kd_z 0.5 (as gym-pybullet-drones has it).
REPORT_DEFAULTS = MellingerGains(kd_z=0.5)
# The report's "Tuned" row.
REPORT_TUNED = MellingerGains(
    kp_xy=0.364, kp_z=1.169, ki_xy=0.052, ki_z=0.052, kd_xy=0.234, kd_z=0.586,
    kR_xy=64786.842, kR_z=55531.579, ki_m_xy=0.0, ki_m_z=599.666,
    kw_xy=17217.406, kw_z=10330.444,
)

NAMED_SETS: dict[str, MellingerGains] = {
    "firmware": FIRMWARE_DEFAULTS,
    "default": FIRMWARE_DEFAULTS,
    "report-default": REPORT_DEFAULTS,
    "report-tuned": REPORT_TUNED,
}


def validate(gains: MellingerGains) -> MellingerGains:
    """Check every value is a finite number inside :data:`BOUNDS`; return the gains."""
    for name in GAIN_NAMES:
        value = getattr(gains, name)
        lo, hi = BOUNDS[name]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise GainError(f"gain {GROUP}.{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise GainError(f"gain {GROUP}.{name} is {value}; allowed range [{lo:g}, {hi:g}]")
        if not lo <= value <= hi:
            raise GainError(
                f"gain {GROUP}.{name} = {value:g} is out of bounds; allowed range [{lo:g}, {hi:g}]"
            )
    return gains


def _short_name(key: str) -> str:
    if key.startswith(GROUP + "."):
        key = key[len(GROUP) + 1 :]
    if key not in GAIN_NAMES:
        raise GainError(f"unknown gain {key!r}; known: {', '.join(GAIN_NAMES)}")
    return key


def from_mapping(values: Mapping[str, Any], base: MellingerGains = FIRMWARE_DEFAULTS) -> MellingerGains:
    """Gains from ``{name: value}`` (short or ``ctrlMel.`` names) over ``base``; validated."""
    changes: dict[str, float] = {}
    for key, value in values.items():
        name = _short_name(str(key))
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise GainError(f"gain {GROUP}.{name} must be a number, got {value!r}")
        changes[name] = float(value)
    return validate(dataclasses.replace(base, **changes))


def _read_structured(path: Path) -> Any:
    from cfrl.safeload import loads_json, loads_yaml, read_text

    text = read_text(path, "a gain file (JSON or YAML)", GainError)
    if path.suffix.lower() in {".yaml", ".yml"}:
        return loads_yaml(text, path, GainError)
    return loads_json(text, path, GainError)


def gains_from_cfclient(doc: dict[str, Any]) -> MellingerGains:
    """Gains from a cfclient document: its stored ``ctrlMel`` values over the firmware
    defaults (checked as cflib's ``ParamFileManager`` checks a file)."""
    return from_mapping(cfclient_yaml.stored_values(doc, GROUP))


def load_file(path: str | Path) -> MellingerGains:
    """Read a gain file: JSON or YAML, flat ``{name: value}``, ``{"gains": {...}}``, or a
    cfclient persistent-parameter YAML (its ``stored_value`` entries of group ``ctrlMel``)."""
    path = Path(path)
    if path.is_dir():
        raise GainError(f"{path} is a folder, not a gain file (a gains version folder holds "
                        "manifest.json)")
    if not path.is_file():
        raise GainError(f"gain file {path} does not exist")
    data = _read_structured(path)
    if not isinstance(data, dict):
        raise GainError(f"{path}: expected a mapping of gain names to values")
    if data.get("type") == cfclient_yaml.TYPE:
        return gains_from_cfclient(data)
    if "gains" in data:
        data = data["gains"]
        if not isinstance(data, dict):
            raise GainError(f"{path}: 'gains' must be a mapping of names to values")
    return from_mapping(data)


def resolve(spec: str | Path | MellingerGains | None) -> tuple[str, MellingerGains]:
    """Resolve a gain spec to ``(id, gains)``.

    ``spec`` is a named set (``firmware``, ``report-default``, ``report-tuned``), a file path,
    or already a :class:`MellingerGains`.  Versions under ``policies/gains`` are resolved by
    :mod:`cfrl.rl.common.registry`, which calls this for files.
    """
    if spec is None:
        return "firmware", FIRMWARE_DEFAULTS
    if isinstance(spec, MellingerGains):
        return "custom", validate(spec)
    key = str(spec)
    if key in NAMED_SETS:
        return key, NAMED_SETS[key]
    path = Path(key)
    if path.exists():
        return str(path), load_file(path)
    raise GainError(
        f"unknown gain set {key!r}: not one of {', '.join(NAMED_SETS)}, not a version, not a file"
    )
