"""cfclient's persistent-parameter YAML (``type: persistent_param_state``) for gain sets.

cfclient saves and loads parameter sets in this shape, so a lab can move a gain set between
cfclient and cfrl.
"""

from __future__ import annotations

from typing import Any

from cfrl.control.gains import (
    FIRMWARE_DEFAULTS,
    GROUP,
    MellingerGains,
    from_mapping,
)
from cfrl.errors import GainError


def gains_to_cfclient(gains: MellingerGains, defaults: MellingerGains = FIRMWARE_DEFAULTS) -> dict:
    """The cfclient document storing every ``ctrlMel`` value of ``gains``."""
    base = defaults.to_params()
    return {
        "type": "persistent_param_state",
        "version": "1",
        "params": {
            name: {"is_stored": True, "default_value": base[name], "stored_value": value}
            for name, value in gains.to_params().items()
        },
    }


def gains_from_cfclient(doc: dict[str, Any]) -> MellingerGains:
    """Gains from a cfclient document: stored ``ctrlMel`` values over the firmware defaults.

    Parameters of other groups are ignored: a cfclient file may hold a whole drone's state.
    """
    if doc.get("type") != "persistent_param_state":
        raise GainError("not a cfclient persistent_param_state document")
    params = doc.get("params")
    if not isinstance(params, dict):
        raise GainError("cfclient document has no 'params' mapping")
    values: dict[str, float] = {}
    for name, entry in params.items():
        if not str(name).startswith(GROUP + "."):
            continue
        if not isinstance(entry, dict):
            raise GainError(f"cfclient entry {name} is not a mapping")
        if entry.get("is_stored", True) and "stored_value" in entry:
            values[name] = entry["stored_value"]
        elif "default_value" in entry:
            values[name] = entry["default_value"]
    return from_mapping(values)
