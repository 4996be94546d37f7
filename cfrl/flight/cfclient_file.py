"""cfclient's persistent-parameter files, read and written by cflib's own ``ParamFileManager``.

cfclient's parameter tab saves the drone's *stored* persistent parameters as YAML
(``type: persistent_param_state``, ``version: '1'``, ``params: {group.name: {is_stored,
default_value, stored_value}}``) and, loading such a file, sets and stores each entry marked
``is_stored`` and leaves every other parameter alone.  cfrl reads and writes the files with
the same cflib class, so what one accepts the other accepts, and imports with the same rule:
only stored entries change.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Mapping
from pathlib import Path

from cflib.crazyflie.param import PersistentParamState
from cflib.localization.param_io import ParamFileManager

from cfrl.control.gains import GROUP
from cfrl.errors import GainError


def read_param_file(path: str | Path) -> dict[str, PersistentParamState]:
    """Every entry of a cfclient parameter file; :class:`GainError` with one line if cflib's
    reader refuses it (wrong or missing ``type``/``version``, an entry without its three
    fields) or it is not a readable YAML text file."""
    p = Path(path)
    if p.is_dir():
        raise GainError(f"{p} is a folder, not a cfclient parameter file")
    if not p.is_file():
        raise GainError(f"{p} does not exist")
    from cfrl.safeload import loads_yaml, read_text

    text = read_text(p, "a cfclient parameter file (YAML)", GainError)
    doc = loads_yaml(text, p, GainError)
    if not isinstance(doc, dict):
        raise GainError(f"{p}: not a cfclient persistent_param_state document")
    params = doc.get(ParamFileManager.PARAMS_ID)
    if params is not None and not isinstance(params, dict):
        raise GainError(f"{p}: 'params' must be a mapping of parameter names to entries")
    for name, entry in (params or {}).items():
        if not isinstance(entry, dict):
            raise GainError(f"{p}: entry {name} is not a mapping")
    noise = io.StringIO()
    try:
        with contextlib.redirect_stdout(noise):  # cflib prints YAML errors; we parsed first
            states = ParamFileManager.read(str(p))
    except KeyError as exc:
        raise GainError(f"{p}: an entry lacks its {exc.args[0]!r} field (cfclient writes "
                        "is_stored, default_value and stored_value)") from exc
    except Exception as exc:  # noqa: BLE001 - cflib raises bare Exception with its reason
        raise GainError(f"{p}: {exc} (cfclient's ParamFileManager refuses the file)") from exc
    return dict(states)


def stored_gains(states: Mapping[str, PersistentParamState]) -> dict[str, float]:
    """The ``ctrlMel`` entries marked stored, ``{name: stored_value}``; what a cfclient load
    would change among the gains."""
    out: dict[str, float] = {}
    for name, st in states.items():
        if str(name).startswith(GROUP + ".") and st.is_stored:
            if isinstance(st.stored_value, bool) or not isinstance(st.stored_value, int | float):
                raise GainError(f"cfclient entry {name}: stored_value must be a number, "
                                f"got {st.stored_value!r}")
            out[str(name)] = float(st.stored_value)
    return out


def write_param_file(path: str | Path, states: Mapping[str, PersistentParamState]) -> None:
    """Write ``states`` with cflib's writer (the caller makes the write atomic)."""
    ParamFileManager.write(str(path), dict(states))


def state(is_stored: bool, default_value: float | int | None, stored_value: float | int | None
          ) -> PersistentParamState:
    """One entry as cflib represents it."""
    return PersistentParamState(is_stored, default_value, stored_value)
