"""Gain sets from cfclient's persistent-parameter documents (``type: persistent_param_state``).

A gain *file* given to ``--gains`` or ``params push`` may be such a document; it is checked as
cflib's ``ParamFileManager`` checks a file (``type``, ``version`` '1', every entry with
``is_stored``, ``default_value`` and ``stored_value``) and its stored ``ctrlMel`` entries are
the set, over the firmware defaults.  Files are read and written with cflib's own class in
:mod:`cfrl.flight.cfclient_file` (this layer does not import cflib); ``cfrl params import``
applies only the stored entries over the drone's own values, as cfclient does.
"""

from __future__ import annotations

from typing import Any

from cfrl.errors import GainError

TYPE = "persistent_param_state"
VERSION = "1"
FIELDS = ("is_stored", "default_value", "stored_value")


def stored_values(doc: dict[str, Any], group: str) -> dict[str, Any]:
    """The stored values of ``group``'s parameters in a cfclient document, by full name
    (:func:`cfrl.control.gains.load_file` makes a gain set of them over the firmware defaults).

    Parameters of other groups are ignored: a cfclient file may hold a whole drone's state.
    """
    if "type" not in doc:
        raise GainError("cfclient document: Type field missing")
    if doc.get("type") != TYPE:
        raise GainError(f"cfclient document: Unsupported file type {doc.get('type')!r}")
    if "version" not in doc:
        raise GainError("cfclient document: Version field missing")
    if doc.get("version") != VERSION:
        raise GainError(f"cfclient document: Unsupported file version {doc.get('version')!r}")
    params = doc.get("params") or {}
    if not isinstance(params, dict):
        raise GainError("cfclient document: 'params' is not a mapping")
    values: dict[str, Any] = {}
    for name, entry in params.items():
        if not isinstance(entry, dict):
            raise GainError(f"cfclient entry {name} is not a mapping")
        missing = [f for f in FIELDS if f not in entry]
        if missing:
            raise GainError(f"cfclient entry {name} lacks {', '.join(missing)}")
        if str(name).startswith(group + ".") and entry["is_stored"]:
            values[name] = entry["stored_value"]
    return values
