"""A lab's fleet: crazyswarm2's ``crazyflies.yaml`` as it is, or cfrl's minimal form.

crazyswarm2 keeps the fleet under ``robots:``, one entry per drone by name, each with ``uri``,
``enabled``, ``initial_position`` [x, y, z] m and ``type`` (a key of ``robot_types``); its
other sections (``robot_types``' motion capture and battery settings, ``all``) are read only
as far as naming a type goes.  cfrl's own form is a list::

    drones:
      - {name: cf1, uri: "sim://?seed=1", initial_position: [0, 0, 0]}

``enabled`` defaults to true and ``initial_position`` to the origin in both.  A bad file is
one :class:`~cfrl.errors.ConfigError` line naming the entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError
from cfrl.flight.connection import check_uri
from cfrl.safeload import loads_yaml, read_text


@dataclass(frozen=True)
class FleetDrone:
    """One drone of a fleet: its name, link URI and start position (m, world)."""

    name: str
    uri: str
    initial_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    type: str = ""
    enabled: bool = True


@dataclass(frozen=True)
class Fleet:
    """The drones of a fleet file, in the file's order."""

    drones: tuple[FleetDrone, ...]
    source: str
    """The file read (``crazyswarm2`` or ``cfrl`` form says :attr:`form`)."""
    form: str

    @property
    def enabled(self) -> tuple[FleetDrone, ...]:
        return tuple(d for d in self.drones if d.enabled)


def _entry(name: Any, e: Any, where: str, types: dict[str, Any] | None) -> FleetDrone:
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{where}: a drone needs a name, got {name!r}")
    if not isinstance(e, dict):
        raise ConfigError(f"{where}: drone {name!r} is not a mapping")
    uri = e.get("uri")
    if not isinstance(uri, str):
        raise ConfigError(f"{where}: drone {name!r} has no uri")
    try:
        check_uri(uri)
    except ConfigError as exc:
        raise ConfigError(f"{where}: drone {name!r}: {exc}") from None
    enabled = e.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError(f"{where}: drone {name!r}: enabled must be true or false, got {enabled!r}")
    pos = e.get("initial_position", [0.0, 0.0, 0.0])
    number = lambda v: isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)  # noqa: E731
    if not (isinstance(pos, list | tuple) and len(pos) == 3 and all(number(v) for v in pos)):
        raise ConfigError(f"{where}: drone {name!r}: initial_position must be three finite numbers (m), "
                          f"got {pos!r}")
    kind = e.get("type", "")
    if not isinstance(kind, str):
        raise ConfigError(f"{where}: drone {name!r}: type must be a name, got {kind!r}")
    if kind and types is not None and kind not in types:
        raise ConfigError(f"{where}: drone {name!r}: type {kind!r} is not under robot_types "
                          f"({', '.join(sorted(types)) or 'none'})")
    return FleetDrone(name.strip(), uri, tuple(float(v) for v in pos), kind, enabled)  # type: ignore[arg-type]


def parse_fleet(doc: Any, where: str) -> Fleet:
    """A :class:`Fleet` from a parsed document (see the module notes)."""
    if not isinstance(doc, dict) or not ({"robots", "drones"} & set(doc)):
        raise ConfigError(f"{where}: not a fleet file (crazyswarm2's robots: or cfrl's drones:)")
    if "robots" in doc:
        robots, types = doc["robots"], doc.get("robot_types")
        if not isinstance(robots, dict) or not robots:
            raise ConfigError(f"{where}: robots: must map each drone's name to its entry")
        if types is not None and not isinstance(types, dict):
            raise ConfigError(f"{where}: robot_types: must be a mapping")
        drones = tuple(_entry(n, e, where, types) for n, e in robots.items())
        form = "crazyswarm2"
    else:
        items = doc["drones"]
        if not isinstance(items, list) or not items:
            raise ConfigError(f"{where}: drones: must be a list of entries")
        drones = tuple(_entry(e.get("name") if isinstance(e, dict) else None, e, where, None) for e in items)
        form = "cfrl"
    for key, what in (("name", "name"), ("uri", "uri")):
        seen: dict[str, str] = {}
        for d in drones:
            v = getattr(d, key)
            if v in seen:
                raise ConfigError(f"{where}: drones {seen[v]!r} and {d.name!r} have the same {what} {v!r}")
            seen[v] = d.name
    if not any(d.enabled for d in drones):
        raise ConfigError(f"{where}: no drone is enabled")
    return Fleet(drones, where, form)


SIM_TYPE = "cfrl_sim"
"""The ``robot_types`` key :func:`crazyswarm2_yaml` gives simulated drones."""


def crazyswarm2_yaml(drones: list[FleetDrone] | tuple[FleetDrone, ...]) -> str:
    """crazyswarm2's ``crazyflies.yaml`` listing ``drones`` (``robots:`` by name with ``uri``,
    ``enabled``, ``initial_position`` m and ``type``; each type named under ``robot_types``
    with motion capture off and ``big_quad: false``): what :func:`load_fleet` reads back."""
    import yaml

    types = {d.type or SIM_TYPE for d in drones}
    doc = {"robots": {d.name: {"enabled": d.enabled, "uri": d.uri,
                               "initial_position": [float(v) for v in d.initial_position],
                               "type": d.type or SIM_TYPE} for d in drones},
           "robot_types": {t: {"motion_capture": {"enabled": False}, "big_quad": False}
                           for t in sorted(types)}}
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    parse_fleet(yaml.safe_load(text), "the fleet written")  # what is written reads back
    return text


def load_fleet(path: str | Path) -> Fleet:
    """The fleet in the YAML file ``path`` (one ConfigError line for any problem)."""
    p = Path(path)
    return parse_fleet(loads_yaml(read_text(p, "a fleet file"), p), str(p))
