"""Versioned artifacts under ``policies/``: ``policies/<kind>/vN/`` with a manifest.

Every version folder holds ``manifest.json`` with, among what its writer adds, ``files``:
``{relative path: sha256}`` for every other file in the folder.  :func:`verify` recomputes
them before anything is used, so a tampered or half-written version is refused.  Layout in
the style of rl-baselines3-zoo: one folder per version with the config that made it and the
evaluation that judged it.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfrl.errors import ArtifactError

MANIFEST = "manifest.json"
KINDS = ("gains", "hover")
_VERSION = re.compile(r"^v(\d+)$")


def policies_root() -> Path:
    """The ``policies/`` folder: ``$CFRL_POLICIES`` or ``./policies``."""
    return Path(os.environ.get("CFRL_POLICIES", "policies"))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class Version:
    """One version folder and its manifest."""

    kind: str
    name: str
    path: Path
    manifest: dict[str, Any]


def _kind_dir(kind: str, root: Path | None = None) -> Path:
    if kind not in KINDS:
        raise ArtifactError(f"unknown artifact kind {kind!r}")
    return (root or policies_root()) / kind


def list_versions(kind: str, root: Path | None = None) -> list[str]:
    """Version names (``v1``, ``v2`` …) in numeric order."""
    d = _kind_dir(kind, root)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p.name) for p in d.iterdir()
             if p.is_dir() and (m := _VERSION.match(p.name))]
    return [name for _, name in sorted(found)]


def next_version(kind: str, root: Path | None = None) -> str:
    names = list_versions(kind, root)
    return f"v{int(names[-1][1:]) + 1 if names else 1}"


def write_version(kind: str, files: dict[str, bytes | Path], manifest: dict[str, Any],
                  root: Path | None = None, name: str | None = None) -> Version:
    """Write a new version atomically: files into a temporary folder, hashes into the
    manifest, then one rename.  A crash leaves no half-written ``vN``."""
    d = _kind_dir(kind, root)
    d.mkdir(parents=True, exist_ok=True)
    name = name or next_version(kind, root)
    final = d / name
    if final.exists():
        raise ArtifactError(f"{final} already exists")
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=d))
    try:
        hashes: dict[str, str] = {}
        for rel, content in files.items():
            target = tmp / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(content, Path):
                shutil.copyfile(content, target)
            else:
                target.write_bytes(content)
            hashes[rel] = sha256_file(target)
        full = {**manifest, "kind": kind, "version": name, "files": hashes}
        (tmp / MANIFEST).write_text(json.dumps(full, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Version(kind=kind, name=name, path=final, manifest=full)


def verify(path: Path) -> dict[str, Any]:
    """Check a version folder against its manifest; return the manifest."""
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise ArtifactError(f"{path}: no {MANIFEST}")
    try:
        manifest = json.loads(mpath.read_text())
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"{mpath}: manifest is not valid JSON") from exc
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise ArtifactError(f"{mpath}: manifest lists no files")
    for rel, want in files.items():
        f = path / rel
        if not f.is_file():
            raise ArtifactError(f"{path}: {rel} is missing")
        got = sha256_file(f)
        if got != want:
            raise ArtifactError(
                f"{path}: {rel} fails its sha256 check (manifest {want[:12]}…, file {got[:12]}…)"
            )
    return manifest


def resolve(kind: str, spec: str, root: Path | None = None) -> Version:
    """A verified version from ``vN``, ``latest`` or a folder path."""
    if spec == "latest":
        names = list_versions(kind, root)
        if not names:
            raise ArtifactError(f"no {kind} versions under {_kind_dir(kind, root)}")
        spec = names[-1]
    if _VERSION.match(spec):
        path = _kind_dir(kind, root) / spec
        if not path.is_dir():
            have = ", ".join(list_versions(kind, root)) or "none"
            raise ArtifactError(f"no {kind} version {spec} (have: {have})")
    else:
        path = Path(spec)
        if not path.is_dir():
            raise ArtifactError(f"{spec} is neither a {kind} version nor a folder")
    manifest = verify(path)
    return Version(kind=kind, name=manifest.get("version", path.name), path=path,
                   manifest=manifest)


GAINS_FILE = "gains.json"
"""In a gains version: ``{"ctrlMel.kp_xy": 0.4, …}``, loadable by ``gains.load_file``."""


def resolve_gains(spec: str | None, root: Path | None = None) -> tuple[str, Any, str]:
    """A gain set from a version (``vN``/``latest``), a named set or a file.

    Returns ``(id, MellingerGains, sha256 of the values)``; a version is verified first.
    """
    from cfrl.control import gains as g

    if spec is not None and (spec == "latest" or _VERSION.match(spec)):
        v = resolve("gains", spec, root)
        gs = g.load_file(v.path / GAINS_FILE)
        return f"gains/{v.name}", gs, gs.sha256()
    ident, gs = g.resolve(spec)
    return ident, gs, gs.sha256()
