"""Named airframe models: the built-in ``cf2x`` and calibrated ones stored as JSON.

A calibrated model lives in ``<policies root>/models/<NAME>.json`` (root ``$CFRL_POLICIES``
or ``./policies``), written by ``cfrl sim calibrate``.  The file holds every :class:`CF2X`
constant (SI units), the aerodynamic effects it was fitted with, what was fitted and to which
flights, and a sha256 of the constants so a hand-edited file is noticed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfrl.errors import ArtifactError, ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.sim.aero import AeroOptions
from cfrl.sim.effects import NONE, Effects

MODELS_DIR = "models"
FORMAT_VERSION = 1
BUILTIN: dict[str, CF2X] = {"cf2x": DEFAULT_MODEL}
"""Models that need no file: the report's CF2X (gym-pybullet-drones ``cf2x.urdf``)."""
_NAME = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")
_FIELDS = {f.name: f for f in dataclasses.fields(CF2X)}


@dataclass(frozen=True)
class NamedModel:
    """A model with what it takes to fly it as it was fitted.

    ``aero`` are the effects simulated while it was fitted (fly it with them to reproduce its
    results); ``effects`` the identified effects between controller and rotors
    (:mod:`cfrl.sim.effects`, each switchable in the file's ``effects`` table); ``info`` is
    the rest of the file (fitted parameters, flights, gaps).
    """

    name: str
    model: CF2X
    aero: AeroOptions = AeroOptions()
    effects: Effects = NONE
    info: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


SHIPPED_DIR = Path(__file__).resolve().parents[2] / "policies" / MODELS_DIR
"""The models that ship with cfrl (the repository's ``policies/models``), found from any
working directory after the user's own."""


def models_dir(root: Path | None = None) -> Path:
    """The folder of calibrated models: ``<root>/models`` (root ``$CFRL_POLICIES`` or ./policies)."""
    base = root if root is not None else Path(os.environ.get("CFRL_POLICIES", "policies"))
    return base / MODELS_DIR


def _model_path(name: str, root: Path | None) -> Path | None:
    """The file of model ``name``: the user's folder first, then the shipped models."""
    for d in (models_dir(root), SHIPPED_DIR):
        p = d / f"{name}.json"
        if p.is_file():
            return p
    return None


def check_name(name: str) -> str:
    """``name`` if it can name a model file (lower case, digits, ``_ . -``), else ConfigError."""
    if not _NAME.match(name or ""):
        raise ConfigError(f"model name {name!r} must be 1-64 characters of a-z, 0-9, '_', '.', '-' "
                          "starting with a letter or digit")
    return name


def model_sha256(model: CF2X) -> str:
    """sha256 of the model's constants as canonical JSON (the name excluded)."""
    consts = {k: v for k, v in model.to_dict().items() if k != "name"}
    return hashlib.sha256(json.dumps(consts, sort_keys=True).encode()).hexdigest()


def list_models(root: Path | None = None) -> list[str]:
    """Built-in names, then the calibrated models on disk, sorted."""
    found: set[str] = set()
    for d in (models_dir(root), SHIPPED_DIR):
        if d.is_dir():
            found.update(p.stem for p in d.glob("*.json"))
    return list(BUILTIN) + sorted(n for n in found if n not in BUILTIN)


def _model_from(doc: dict[str, Any], path: Path) -> CF2X:
    consts = doc.get("model")
    if not isinstance(consts, dict):
        raise ArtifactError(f"{path}: no 'model' table of constants")
    unknown = set(consts) - set(_FIELDS)
    if unknown:
        raise ArtifactError(f"{path}: unknown model constants {', '.join(sorted(unknown))}")
    values: dict[str, Any] = {}
    for k, v in consts.items():
        if k == "name":
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ArtifactError(f"{path}: model constant {k} must be a finite number, got {v!r}")
        values[k] = float(v)
    model = dataclasses.replace(DEFAULT_MODEL, **values, name=str(doc.get("name", path.stem)))
    want = doc.get("model_sha256")
    if want is not None and want != model_sha256(model):
        raise ArtifactError(f"{path}: the model constants do not match their sha256 (edited by hand?)")
    if model.mass <= 0 or model.kf <= 0 or model.pwm2rpm_scale <= 0 or model.motor_tau < 0:
        raise ArtifactError(f"{path}: mass, kf and pwm2rpm_scale must be positive, motor_tau >= 0")
    return model


def load_named(name: str, root: Path | None = None) -> NamedModel:
    """The model called ``name``: built in, or ``<root>/models/<name>.json``."""
    check_name(name)
    if name in BUILTIN:
        return NamedModel(name=name, model=BUILTIN[name])
    path = _model_path(name, root)
    if path is None:
        known = ", ".join(list_models(root))
        raise ConfigError(f"unknown model {name!r} (not in {models_dir(root)} nor {SHIPPED_DIR}); "
                          f"known: {known}")
    from cfrl.safeload import loads_json, read_text

    try:
        doc = loads_json(read_text(path, "a cfrl model file (JSON)"), path)
    except ConfigError as exc:
        raise ArtifactError(f"not a readable model file: {exc}") from exc
    if not isinstance(doc, dict) or doc.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(f"{path}: not a cfrl model file of format version {FORMAT_VERSION}")
    aero_doc = doc.get("aero", {})
    aero = AeroOptions(ground_effect=bool(aero_doc.get("ground_effect", False)),
                       drag=bool(aero_doc.get("drag", False)))
    effects = NONE
    if "effects" in doc:
        try:
            effects = Effects.from_dict(doc["effects"])
        except (TypeError, ValueError) as exc:
            raise ArtifactError(f"{path}: bad effects table ({exc})") from exc
        if doc.get("effects_sha256") != effects_sha256(effects):
            raise ArtifactError(f"{path}: the effects do not match their sha256 (edited by hand?)")
    info = {k: v for k, v in doc.items() if k not in ("model", "aero", "effects")}
    return NamedModel(name=name, model=_model_from(doc, path), aero=aero, effects=effects, info=info,
                      path=path)


def effects_sha256(effects: Effects) -> str:
    """sha256 of the effects table as canonical JSON."""
    return hashlib.sha256(json.dumps(effects.to_dict(), sort_keys=True).encode()).hexdigest()


def load_model(name: str, root: Path | None = None) -> CF2X:
    """The :class:`CF2X` constants of the model called ``name``."""
    return load_named(name, root).model


def check_new(name: str, root: Path | None = None, force: bool = False) -> Path:
    """Where model ``name`` would be written; ConfigError when a built-in or (without
    ``force``) an existing model has that name."""
    check_name(name)
    if name in BUILTIN:
        raise ConfigError(f"{name!r} is a built-in model; choose another name")
    path = models_dir(root) / f"{name}.json"
    if not force and path.exists():
        raise ConfigError(f"model {name!r} exists ({path}); choose another name or --force to replace it")
    return path


def save_model(name: str, model: CF2X, aero: AeroOptions, info: dict[str, Any],
               root: Path | None = None, force: bool = False, effects: Effects = NONE) -> Path:
    """Write a calibrated model as ``<root>/models/<name>.json`` (atomically).  An existing
    model of that name is replaced only with ``force``.  ``info`` is stored beside the
    constants (fitted values, flights, gaps)."""
    check_new(name, root, force)
    model = model.replace(name=name)
    doc = {"format_version": FORMAT_VERSION, "name": name, **info,
           "model": {k: v for k, v in model.to_dict().items() if k != "name"},
           "model_sha256": model_sha256(model),
           "aero": {"ground_effect": aero.ground_effect, "drag": aero.drag}}
    if effects.any:
        doc["effects"] = effects.to_dict()
        doc["effects_sha256"] = effects_sha256(effects)
    d = models_dir(root)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{name}.json"
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
