"""Gain-set operations on a connected drone: pull, diff, push (verified, restored on failure),
persist to EEPROM, reset to the firmware defaults, cfclient YAML export.

A push never writes anything before the whole set passed :func:`cfrl.control.gains.validate`
and every name was found writable in the drone's parameter table.  After writing it reads
every value back from the drone; on any failure it writes back what was there before (and
the EEPROM state, for ``persist``) and raises.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cfrl.control.gains import FIRMWARE_DEFAULTS, GAIN_NAMES, GROUP, MellingerGains, validate
from cfrl.errors import CfrlError, FlightError, GainError
from cfrl.flight import paramio
from cfrl.flight.connection import Drone

log = logging.getLogger(__name__)

CONTROLLER_PARAM = "stabilizer.controller"
ESTIMATOR_PARAM = "stabilizer.estimator"
MELLINGER = 2
CONTROLLERS = {0: "auto", 1: "PID", 2: "Mellinger", 3: "INDI", 4: "Brescianini", 5: "Lee"}
ESTIMATORS = {0: "auto", 1: "complementary", 2: "Kalman", 3: "UKF"}

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ParamChange:
    """One parameter of a push or diff: the drone's value and the requested one."""

    name: str
    old: float
    new: float

    @property
    def changed(self) -> bool:
        """True when the firmware would hold a different value afterwards."""
        return self.old != self.new


@dataclass
class PushReport:
    """What a push did (or, for a dry run, would do)."""

    uri: str
    gains_id: str
    gains_sha256: str
    changes: list[ParamChange]
    dry_run: bool
    persisted: bool = False
    verified: bool = False
    written: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"uri": self.uri, "gains": self.gains_id, "gains_sha256": self.gains_sha256,
                "dry_run": self.dry_run, "verified": self.verified, "persisted": self.persisted,
                "changed": sum(c.changed for c in self.changes), "written": list(self.written),
                "params": [{"name": c.name, "old": c.old, "new": c.new, "changed": c.changed}
                           for c in self.changes]}


def gain_param_names() -> list[str]:
    """``ctrlMel.*`` names of every gain cfrl manages, in :class:`MellingerGains` order."""
    return [f"{GROUP}.{n}" for n in GAIN_NAMES]


def _require_writable(drone: Drone, names: list[str]) -> None:
    missing = [n for n in names if not paramio.has_param(drone, n)]
    if missing:
        raise GainError(f"the drone at {drone.uri} has no parameter {', '.join(missing)}; "
                        "is its firmware built with the Mellinger controller?")
    for n in names:
        el = drone.cf.param.toc.get_element_by_complete_name(n)
        if el.access == el.RO_ACCESS:
            raise GainError(f"parameter {n} is read-only on the drone at {drone.uri}")


def read_values(drone: Drone, names: list[str], timeout_s: float = paramio.DEFAULT_TIMEOUT_S
                ) -> dict[str, float]:
    """Fresh reads of ``names`` from the drone, as numbers."""
    return {n: paramio.read(drone, n, timeout_s) for n in names}


def pull(drone: Drone) -> dict[str, float]:
    """The drone's ``ctrlMel`` gains and selected controller, read fresh."""
    names = [n for n in gain_param_names() if paramio.has_param(drone, n)]
    if not names:
        raise FlightError(f"the drone at {drone.uri} has no {GROUP} parameters")
    values = read_values(drone, names)
    if paramio.has_param(drone, CONTROLLER_PARAM):
        values[CONTROLLER_PARAM] = paramio.read(drone, CONTROLLER_PARAM)
    return values


def diff(drone: Drone, gains: MellingerGains) -> list[ParamChange]:
    """The drone's values against ``gains`` (as the firmware would store them), plus the
    controller against Mellinger."""
    validate(gains)
    names = gain_param_names()
    _require_writable(drone, names)
    now = read_values(drone, names)
    target = gains.to_params()
    rows = [ParamChange(n, now[n], paramio.as_firmware(drone, n, target[n])) for n in names]
    if paramio.has_param(drone, CONTROLLER_PARAM):
        rows.append(ParamChange(CONTROLLER_PARAM, paramio.read(drone, CONTROLLER_PARAM), MELLINGER))
    return rows


def _write_verified(drone: Drone, values: dict[str, float], done: list[str],
                    progress: Progress | None) -> None:
    for name, value in values.items():
        want = paramio.as_firmware(drone, name, value)
        echo = paramio.write(drone, name, want)
        done.append(name)
        if echo != want:
            raise FlightError(f"the drone echoed {name} = {echo!r} after a write of {want!r}")
        if progress:
            progress(name)
    # Read every value back (not the echo: a fresh read of what the firmware holds now).
    back = read_values(drone, list(values))
    bad = [f"{n} = {back[n]!r} (wanted {paramio.as_firmware(drone, n, v)!r})"
           for n, v in values.items() if back[n] != paramio.as_firmware(drone, n, v)]
    if bad:
        raise FlightError("read-back does not match: " + "; ".join(bad))


def _persist_verified(drone: Drone, values: dict[str, float]) -> None:
    for name in values:
        paramio.persistent_store(drone, name)
    for name, value in values.items():
        st = paramio.persistent_state(drone, name)
        want = paramio.as_firmware(drone, name, value)
        if not st.is_stored or st.stored_value != want:
            raise FlightError(f"EEPROM holds {name} = {st.stored_value!r} (stored: {st.is_stored}), "
                              f"wanted {want!r}")


def _restore(drone: Drone, old: dict[str, float], old_eeprom: dict[str, paramio.PersistentState]
             ) -> list[str]:
    """Put back the old RAM values and EEPROM states; return what could not be restored."""
    failed: list[str] = []
    for name, value in old.items():
        try:
            if paramio.write(drone, name, value) != value:
                failed.append(name)
        except CfrlError:
            failed.append(name)
    for name, st in old_eeprom.items():
        try:
            if st.is_stored:
                # The old stored value may differ from the old RAM value: store it, then put
                # the RAM value back.
                paramio.write(drone, name, st.stored_value)  # type: ignore[arg-type]
                paramio.persistent_store(drone, name)
                paramio.write(drone, name, old[name])
            else:
                paramio.persistent_clear(drone, name)
        except CfrlError:
            failed.append(f"{name} (EEPROM)")
    return failed


def push(drone: Drone, gains: MellingerGains, gains_id: str, *, persist: bool = False,
         dry_run: bool = False, progress: Progress | None = None,
         extra: dict[str, float] | None = None) -> PushReport:
    """Push a gain set: validate, compare, select Mellinger, write, read back, verify.

    With ``persist`` the gains (and the controller choice, when the firmware marks it
    persistent) are then stored in EEPROM and the stored values verified.  On any failure the
    previous values are written back and :class:`FlightError` is raised.  ``extra``: other
    firmware parameters the set carries (a trimmed set's ``posCtlPid.thrustBase``), written,
    verified, stored and restored with the gains.
    """
    validate(gains)  # raises GainError before anything touches the drone
    names = gain_param_names()
    extra = dict(extra or {})
    _require_writable(drone, names + [CONTROLLER_PARAM] + list(extra))
    target = {CONTROLLER_PARAM: float(MELLINGER), **gains.to_params(), **extra}
    old = read_values(drone, list(target))
    changes = [ParamChange(n, old[n], paramio.as_firmware(drone, n, v)) for n, v in target.items()]
    report = PushReport(uri=drone.uri, gains_id=gains_id, gains_sha256=gains.sha256(),
                        changes=changes, dry_run=dry_run)
    if dry_run:
        return report
    persist_names = [n for n in target if paramio.is_persistent(drone, n)] if persist else []
    if persist and not any(n.startswith(GROUP + ".") for n in persist_names):
        raise FlightError(f"the drone at {drone.uri} does not mark the {GROUP} gains persistent")
    old_eeprom = {n: paramio.persistent_state(drone, n) for n in persist_names}
    try:
        _write_verified(drone, target, report.written, progress)
        report.verified = True
        if persist:
            _persist_verified(drone, {n: target[n] for n in persist_names})
            report.persisted = True
    except BaseException as exc:  # Ctrl-C mid-push must restore too
        failed = _restore(drone, old, old_eeprom)
        tail = ("restored the previous values" if not failed
                else f"could NOT restore {', '.join(failed)}")
        if isinstance(exc, CfrlError):
            raise FlightError(f"push of {gains_id} failed: {exc}; {tail}") from exc
        raise
    return report


def undo(drone: Drone, report: PushReport) -> list[str]:
    """Write back the values a verified push found (its ``changes``' old values, RAM only);
    return the names that could not be restored."""
    return _restore(drone, {c.name: c.old for c in report.changes}, {})


@dataclass
class ResetReport:
    """What :func:`reset` did: values before and after, and which EEPROM entries it cleared."""

    changes: list[ParamChange]
    cleared: list[str]


def reset(drone: Drone, progress: Progress | None = None) -> ResetReport:
    """Put every ``ctrlMel`` gain back to the firmware's default and clear its EEPROM value.

    The default is the one the firmware reports for each persistent parameter (so a
    firmware with other defaults is honoured), else :data:`FIRMWARE_DEFAULTS`.
    """
    names = gain_param_names()
    _require_writable(drone, names)
    fallback = FIRMWARE_DEFAULTS.to_params()
    old = read_values(drone, names)
    defaults: dict[str, float] = {}
    stored: list[str] = []
    for n in names:
        if paramio.is_persistent(drone, n):
            st = paramio.persistent_state(drone, n)
            defaults[n] = float(st.default_value)
            if st.is_stored:
                stored.append(n)
        else:
            defaults[n] = fallback[n]
    done: list[str] = []
    try:
        _write_verified(drone, defaults, done, progress)
        for n in stored:
            paramio.persistent_clear(drone, n)
    except BaseException as exc:
        failed = _restore(drone, {n: old[n] for n in done}, {})
        if isinstance(exc, CfrlError):
            tail = "restored the previous values" if not failed else f"could NOT restore {failed}"
            raise FlightError(f"reset failed: {exc}; {tail}") from exc
        raise
    return ResetReport(changes=[ParamChange(n, old[n], paramio.as_firmware(drone, n, defaults[n]))
                                for n in names], cleared=stored)


def export_cfclient(drone: Drone, stored_only: bool = False) -> dict[str, Any]:
    """The drone's gains as cfclient entries (``{name: PersistentParamState}``).

    By default every gain is an entry stored with what the drone runs now (so cfclient,
    loading the file, stores this gain set); with ``stored_only`` only the gains stored in
    EEPROM, with their stored values, as cfclient's own "dump" writes them.
    """
    from cfrl.flight.cfclient_file import state

    names = gain_param_names()
    _require_writable(drone, names)
    now = read_values(drone, names)
    out: dict[str, Any] = {}
    for n in names:
        st = (paramio.persistent_state(drone, n) if paramio.is_persistent(drone, n)
              else paramio.PersistentState(False, FIRMWARE_DEFAULTS.to_params()[n], None))
        if stored_only:
            if st.is_stored:
                out[n] = state(True, st.default_value, st.stored_value)
        else:
            out[n] = state(True, st.default_value, now[n])
    return out


def controller_name(value: float | int) -> str:
    """Human name of a ``stabilizer.controller`` value."""
    return CONTROLLERS.get(int(value), f"unknown ({int(value)})")


def estimator_name(value: float | int) -> str:
    """Human name of a ``stabilizer.estimator`` value."""
    return ESTIMATORS.get(int(value), f"unknown ({int(value)})")
