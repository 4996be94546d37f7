"""Versioned artifacts under ``policies/``: ``policies/<kind>/vN/``, content-addressed.

This module lists, resolves and writes versions, and resolves gain sets.  What a version
folder holds, its id and the check of a folder against them are :mod:`cfrl.rl.common.artifact`
(:func:`~cfrl.rl.common.artifact.content_id`, :func:`~cfrl.rl.common.artifact.verify`); the
pins that refuse an edit resealed with a valid id are :mod:`cfrl.rl.common.pinning`.
:func:`resolve` runs both checks before a version is used, so a tampered or half-written
version is refused with the file named.

The id is what a flight log records and ``policies list`` / ``gains list`` show, so a log
names exactly the bytes that shaped the flight.  Layout in the style of rl-baselines3-zoo:
one folder per version with the config that made it and the evaluation that judged it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfrl.errors import ArtifactError
from cfrl.rl.common.artifact import (
    DIR_MODE,
    FILE_MODE,
    ID_FILE,
    KINDS,
    MANIFEST,
    VERSION_NAME,
    content_id,
    safe_rel,
    sha256_file,
    verify_version,
)
from cfrl.rl.common.pinning import check_pins, pin_entry, pin_version


def policies_root() -> Path:
    """The ``policies/`` folder: ``$CFRL_POLICIES`` or ``./policies``."""
    return Path(os.environ.get("CFRL_POLICIES", "policies"))


@dataclass(frozen=True)
class Version:
    """One verified version folder, its manifest and its id."""

    kind: str
    name: str
    path: Path
    manifest: dict[str, Any]
    id: str = ""


def _kind_dir(kind: str, root: Path | None = None) -> Path:
    if kind not in KINDS:
        raise ArtifactError(f"unknown artifact kind {kind!r}")
    r = root or policies_root()
    if r.exists() and not r.is_dir():
        raise ArtifactError(f"the policies folder {r} is not a folder (CFRL_POLICIES names the folder "
                            "that holds gains/ and hover/)")
    return r / kind


def list_versions(kind: str, root: Path | None = None) -> list[str]:
    """Version names (``v1``, ``v2`` …) in numeric order."""
    d = _kind_dir(kind, root)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p.name) for p in d.iterdir()
             if p.is_dir() and (m := VERSION_NAME.match(p.name))]
    return [name for _, name in sorted(found)]


def next_version(kind: str, root: Path | None = None) -> str:
    names = list_versions(kind, root)
    return f"v{int(names[-1][1:]) + 1 if names else 1}"


def write_version(kind: str, files: dict[str, bytes | Path], manifest: dict[str, Any],
                  root: Path | None = None, name: str | None = None) -> Version:
    """Write a new version atomically: files into a temporary folder, hashes into the
    manifest, the id last, then one rename.  A crash leaves no half-written ``vN``."""
    d = _kind_dir(kind, root)
    d.mkdir(parents=True, exist_ok=True)
    name = name or next_version(kind, root)
    final = d / name
    if final.exists():
        raise ArtifactError(f"{final} already exists")
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=d))
    try:
        os.chmod(tmp, DIR_MODE)
        hashes: dict[str, str] = {}
        for rel, content in files.items():
            target = tmp / safe_rel(rel, final)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.chmod(target.parent, DIR_MODE)
            if isinstance(content, Path):
                shutil.copyfile(content, target)
            else:
                target.write_bytes(content)
            os.chmod(target, FILE_MODE)
            hashes[rel] = sha256_file(target)
        full = {**manifest, "kind": kind, "version": name, "files": hashes}
        mbytes = (json.dumps(full, indent=2, sort_keys=True) + "\n").encode()
        (tmp / MANIFEST).write_bytes(mbytes)
        vid = content_id(mbytes, hashes)
        (tmp / ID_FILE).write_text(vid + "\n")
        for f in (MANIFEST, ID_FILE):
            os.chmod(tmp / f, FILE_MODE)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    pin_version(d.parent, kind, name, pin_entry(full, mbytes, vid))
    return Version(kind=kind, name=name, path=final, manifest=full, id=vid)


def resolve(kind: str, spec: str, root: Path | None = None) -> Version:
    """A verified and pin-checked version from ``vN``, ``latest``, a version id (``sha256:``
    + at least 8 hex digits, unique) or a folder path."""
    v = _resolve_verified(kind, spec, root)
    if not spec.startswith("sha256:"):  # found by id: each candidate was checked in _by_id
        check_pins(kind, v.path, v.manifest, v.id)
    return v


def _resolve_verified(kind: str, spec: str, root: Path | None = None) -> Version:
    """:func:`resolve` without the pins check (the gain values are checked before the pins,
    so each check is seen to refuse on its own)."""
    if spec == "latest":
        names = list_versions(kind, root)
        if not names:
            raise ArtifactError(f"no {kind} versions under {_kind_dir(kind, root)}")
        spec = names[-1]
    if spec.startswith("sha256:"):
        return _by_id(kind, spec, root)
    if VERSION_NAME.match(spec):
        path = _kind_dir(kind, root) / spec
        if path.is_symlink():
            raise ArtifactError(f"{path} is a symbolic link (a version is a folder of its own)")
        if not path.is_dir():
            have = ", ".join(list_versions(kind, root)) or "none"
            raise ArtifactError(f"no {kind} version {spec} (have: {have})")
    else:
        path = Path(spec)
        if not path.is_dir():
            raise ArtifactError(f"{spec} is neither a {kind} version nor a folder")
    manifest, vid = verify_version(path)
    return Version(kind=kind, name=str(manifest.get("version", path.name)), path=path,
                   manifest=manifest, id=vid)


def _by_id(kind: str, spec: str, root: Path | None) -> Version:
    digits = spec[len("sha256:"):]
    if len(digits) < 8 or not re.fullmatch(r"[0-9a-f]+", digits):
        raise ArtifactError(f"{spec!r}: a version id is sha256: and at least 8 lowercase hex digits")
    hits = []
    for name in list_versions(kind, root):
        try:
            v = resolve(kind, name, root)
        except ArtifactError:
            continue  # a broken version has no trustworthy id
        if v.id.startswith(spec):
            hits.append(v)
    if len(hits) != 1:
        what = "no" if not hits else f"{len(hits)}"
        raise ArtifactError(f"{what} {kind} versions have an id starting {spec}")
    return hits[0]


GAINS_FILE = "gains.json"
"""In a gains version: ``{"ctrlMel.kp_xy": 0.4, …}``, loadable by ``gains.load_file``."""


@dataclass(frozen=True)
class GainsRef:
    """A resolved gain set: its id (``gains/vN``, a named set or a file), the gains, the sha256
    of their values and, for a registry version, the version id."""

    ident: str
    gains: Any
    sha256: str
    version_id: str | None = None
    extra_params: dict[str, float] = field(default_factory=dict)
    """Firmware parameters outside ``ctrlMel`` the set carries (a trimmed set's
    ``posCtlPid.thrustBase``, :mod:`cfrl.services.gains_trim`)."""


def load_version_gains(v: Version) -> Any:
    """The verified gains of a gains version: ``gains.json`` listed, hashed, and its values
    equal to the manifest's ``gains_sha256``."""
    from cfrl.control import gains as g

    if GAINS_FILE not in v.manifest.get("files", {}):
        raise ArtifactError(f"{v.path}: {GAINS_FILE} is not covered by the manifest's hashes")
    want = v.manifest.get("gains_sha256")
    if not isinstance(want, str):
        raise ArtifactError(f"{v.path}: the manifest records no gains_sha256 for {GAINS_FILE}")
    gs = g.load_file(v.path / GAINS_FILE)
    if gs.sha256() != want:
        raise ArtifactError(f"{v.path}: the values in {GAINS_FILE} do not match the manifest's "
                            f"gains_sha256 ({want[:12]}…, values {gs.sha256()[:12]}…)")
    return gs


def _extra_params(v: Version) -> dict[str, float]:
    ff = v.manifest.get("feed_forward")
    if not isinstance(ff, dict):
        return {}
    base = ff.get("pid_thrust_base")
    if isinstance(base, bool) or not isinstance(base, int) or not 0 < base <= 65535:
        raise ArtifactError(f"{v.path}: the manifest's feed_forward.pid_thrust_base must be an "
                            f"integer in 1..65535, got {base!r}")
    return {"posCtlPid.thrustBase": float(base)}


def resolve_gains_ref(spec: str | None, root: Path | None = None) -> GainsRef:
    """A gain set from a version (``vN``/``latest``/``sha256:…``), a named set or a file; a
    version is verified first (files, id, values)."""
    from cfrl.control import gains as g

    if spec is not None and (spec == "latest" or VERSION_NAME.match(spec) or spec.startswith("sha256:")
                             or (Path(spec) / MANIFEST).is_file()):
        v = _resolve_verified("gains", spec, root)
        gs = load_version_gains(v)
        if not spec.startswith("sha256:"):
            check_pins("gains", v.path, v.manifest, v.id)
        return GainsRef(f"gains/{v.name}", gs, gs.sha256(), v.id, _extra_params(v))
    ident, gs = g.resolve(spec)
    return GainsRef(ident, gs, gs.sha256(), None)


def resolve_gains(spec: str | None, root: Path | None = None) -> tuple[str, Any, str]:
    """``(id, MellingerGains, sha256 of the values)``; see :func:`resolve_gains_ref`."""
    r = resolve_gains_ref(spec, root)
    return r.ident, r.gains, r.sha256
