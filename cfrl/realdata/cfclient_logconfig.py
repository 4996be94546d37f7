"""cfclient log configurations: the JSON files cfclient saves and ships (``configs/log/…``).

The format, as cfclient writes it::

    {"logconfig": {"logblock": {"name": "Position", "period": 10,
                                "variables": [{"name": "posCtl.targetX", "stored_as": "",
                                               "fetch_as": "float", "type": "TOC"}, …]}}}

``period`` is the block's period in ms (cflib's ``LogConfig(period_in_ms=…)``); ``type`` is
``TOC`` for a logged variable (``Memory`` entries read raw memory addresses, which cfrl does not
do).  The firmware packs at most 26 bytes of values in one block (CRTP's 30-byte payload minus
block id and 3-byte timestamp); cfrl checks that with each variable's ``fetch_as`` size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError

_SIZES = {"uint8_t": 1, "int8_t": 1, "uint16_t": 2, "int16_t": 2, "uint32_t": 4, "int32_t": 4,
          "float": 4, "FP16": 2}
MAX_BLOCK_BYTES = 26
MIN_PERIOD_MS = 10  # the firmware's log period unit is 10 ms


@dataclass(frozen=True)
class LogBlockSpec:
    """One log block: ``name``, ``period_ms``, and ``variables`` as (``group.name``, fetch type)."""

    name: str
    period_ms: int
    variables: tuple[tuple[str, str], ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v for v, _ in self.variables)


def parse_log_config(text: str, source: str = "log config") -> LogBlockSpec:
    """A cfclient log configuration from its JSON text; ConfigError naming the problem."""
    from cfrl.safeload import loads_json

    # the hardened reader: a file nested thousands deep is one line, not a RecursionError
    doc = loads_json(text, source)
    block = doc.get("logconfig", {}).get("logblock") if isinstance(doc, dict) else None
    if not isinstance(block, dict):
        raise ConfigError(f"{source}: not a cfclient log configuration (no logconfig.logblock)")
    name, period, variables = block.get("name"), block.get("period"), block.get("variables")
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(f"{source}: logblock.name must be a non-empty name without '/'")
    if not isinstance(period, int) or isinstance(period, bool) or not MIN_PERIOD_MS <= period <= 2550:
        raise ConfigError(f"{source}: logblock.period must be an integer number of ms in "
                          f"[{MIN_PERIOD_MS}, 2550], got {period!r}")
    if not isinstance(variables, list) or not variables:
        raise ConfigError(f"{source}: logblock.variables must be a non-empty list")
    out: list[tuple[str, str]] = []
    for i, v in enumerate(variables):
        if not isinstance(v, dict) or not isinstance(v.get("name"), str) or "." not in v["name"]:
            raise ConfigError(f"{source}: variable {i} needs a name 'group.name'")
        if v.get("type", "TOC") != "TOC":
            raise ConfigError(f"{source}: variable {v['name']} is of type {v.get('type')!r}; only TOC "
                              "variables can be logged (memory addresses cannot)")
        fetch = v.get("fetch_as") or "float"
        if fetch not in _SIZES:
            raise ConfigError(f"{source}: variable {v['name']} has unknown fetch_as {fetch!r}; one of "
                              f"{', '.join(_SIZES)}")
        out.append((v["name"], fetch))
    size = sum(_SIZES[f] for _, f in out)
    if size > MAX_BLOCK_BYTES:
        raise ConfigError(f"{source}: block {name!r} needs {size} bytes; a log block holds at most "
                          f"{MAX_BLOCK_BYTES}")
    if len({n for n, _ in out}) != len(out):
        raise ConfigError(f"{source}: a variable is listed twice")
    # cfclient's period field is ms; the firmware counts in 10 ms units.
    return LogBlockSpec(name=name, period_ms=int(period), variables=tuple(out))


def read_log_config(path: str | Path) -> LogBlockSpec:
    """Read a cfclient log-configuration file."""
    from cfrl.safeload import read_text

    p = Path(path)
    # bounded and checked before opening: a folder, a device or binary bytes are one line
    text = read_text(p, "a cfclient log configuration (JSON)")
    return parse_log_config(text, str(p))


def log_config_json(spec: LogBlockSpec) -> dict[str, Any]:
    """``spec`` in cfclient's file layout (what cfclient's log-configuration dialog saves)."""
    return {"logconfig": {"logblock": {
        "variables": [{"name": n, "stored_as": "", "fetch_as": f, "type": "TOC"} for n, f in spec.variables],
        "name": spec.name, "period": spec.period_ms}}}
