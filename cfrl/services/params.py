"""``cfrl params pull|push|diff|reset|import|export``: the drone's Mellinger gains.

Every gain set is resolved and validated, and every output path checked, before a link opens.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from cfrl.config import FlightLimits
from cfrl.control.gains import MellingerGains, from_mapping
from cfrl.errors import GainError
from cfrl.flight import params as fparams
from cfrl.services.flight_run import flight_limits, gain_set, gains_ref, open_link, target_uri
from cfrl.services.outputs import check_output, write_atomic, write_with


def params_pull(uri: str | None = None, out: Path | None = None,
                limits: FlightLimits | None = None) -> dict[str, Any]:
    """The drone's Mellinger gains and controller; with ``out``, also a gain file that
    ``params push`` takes back (checked before connecting, written whole)."""
    check_output(out, "--out")
    lim = flight_limits(limits)
    target = target_uri(uri)
    with open_link(target, lim) as drone:
        values = fparams.pull(drone)
    gains = {k: v for k, v in values.items() if k.startswith("ctrlMel.")}
    controller = values.get(fparams.CONTROLLER_PARAM)
    doc = {"uri": target, "pulled_utc": datetime.now(UTC).isoformat(), "gains": gains,
           "controller": fparams.controller_name(controller) if controller is not None else None}
    if out is not None:
        write_atomic(out, json.dumps(doc, indent=2) + "\n", "--out")
        doc["out"] = str(out)
    return doc


def params_push(gainset: str | MellingerGains, uri: str | None = None, *, persist: bool = False,
                dry_run: bool = False, limits: FlightLimits | None = None,
                progress: Callable[[str], None] | None = None) -> fparams.PushReport:
    """Validate, compare, select Mellinger, write, read back and verify a gain set."""
    ref = gains_ref(gainset)  # GainError here, before any connection or write
    lim = flight_limits(limits)
    with open_link(target_uri(uri), lim) as drone:
        return fparams.push(drone, ref.gains, ref.ident, persist=persist, dry_run=dry_run, progress=progress,
                            extra=ref.extra_params)


def params_diff(gainset: str | MellingerGains, uri: str | None = None,
                limits: FlightLimits | None = None) -> dict[str, Any]:
    """The drone's values against a gain set."""
    gid, gains, sha = gain_set(gainset)
    lim = flight_limits(limits)
    with open_link(target_uri(uri), lim) as drone:
        rows = fparams.diff(drone, gains)
    return {"gains": gid, "gains_sha256": sha,
            "params": [{"name": r.name, "drone": r.old, "gainset": r.new, "changed": r.changed}
                       for r in rows],
            "changed": sum(r.changed for r in rows)}


def params_reset(uri: str | None = None, limits: FlightLimits | None = None) -> dict[str, Any]:
    """Every ``ctrlMel`` gain back to the firmware default, EEPROM values cleared."""
    lim = flight_limits(limits)
    with open_link(target_uri(uri), lim) as drone:
        rep = fparams.reset(drone)
    return {"params": [{"name": c.name, "old": c.old, "new": c.new, "changed": c.changed}
                       for c in rep.changes], "cleared": rep.cleared}


def params_import(path: Path, uri: str | None = None, *, persist: bool = False, dry_run: bool = False,
                  limits: FlightLimits | None = None) -> fparams.PushReport:
    """Load a cfclient persistent-parameter file as cfclient does: each ``ctrlMel`` entry
    marked stored is set (and with ``persist`` stored), every other gain keeps the drone's
    value.  The file is read by cflib's ``ParamFileManager`` and the stored values checked
    against the gain bounds before a link opens."""
    from cfrl.flight.cfclient_file import read_param_file, stored_gains

    changes = stored_gains(read_param_file(path))
    if not changes:
        raise GainError(f"{path}: no ctrlMel entry is marked stored; nothing to import")
    from_mapping(changes)  # names and bounds, before any connection
    lim = flight_limits(limits)
    with open_link(target_uri(uri), lim) as drone:
        current = fparams.read_values(drone, fparams.gain_param_names())
        base = MellingerGains(**{k.split(".", 1)[1]: v for k, v in current.items()})
        gains = from_mapping(changes, base=base)
        return fparams.push(drone, gains, str(path), persist=persist, dry_run=dry_run)


def params_export(path: Path, uri: str | None = None, *, stored_only: bool = False,
                  limits: FlightLimits | None = None) -> dict[str, Any]:
    """Write the drone's gains as a cfclient parameter file (cflib's ``ParamFileManager``):
    every gain as a stored entry with its current value, or (``stored_only``) the EEPROM's
    stored gains as cfclient's dump writes them.  The path is checked before connecting."""
    from cfrl.flight.cfclient_file import write_param_file

    check_output(path, "cfclient file")
    lim = flight_limits(limits)
    with open_link(target_uri(uri), lim) as drone:
        states = fparams.export_cfclient(drone, stored_only=stored_only)
    write_with(Path(path), lambda tmp: write_param_file(tmp, states), "cfclient file")
    return {"out": str(path), "params": len(states),
            "stored": sum(bool(st.is_stored) for st in states.values())}
