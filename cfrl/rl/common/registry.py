"""Versioned artifacts under ``policies/``: ``policies/<kind>/vN/``, content-addressed.

Every version folder holds ``manifest.json`` with, among what its writer adds, ``files``:
``{relative path: sha256}`` for every other file in the folder, and ``version.sha256``: the
version id, a sha256 over the manifest's bytes and every listed file (see :func:`content_id`).
:func:`verify` checks all of it before anything is used, so a tampered or half-written
version is refused with the file named:

- a listed file that is missing, or whose sha256 differs;
- a file in the folder that the manifest does not list (nothing is read unhashed);
- a symbolic link anywhere in the folder, or a listed path that leaves the folder
  (absolute, ``..``);
- a manifest whose bytes no longer give the recorded id (an edited ``config.env``, an entry
  dropped from ``files``).

The id is what a flight log records and ``policies list`` / ``gains list`` show, so a log
names exactly the bytes that shaped the flight.  Layout in the style of rl-baselines3-zoo:
one folder per version with the config that made it and the evaluation that judged it.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from cfrl.errors import ArtifactError

MANIFEST = "manifest.json"
ID_FILE = "version.sha256"
"""``sha256:<hex>`` and a newline: the version's id, written last."""
KINDS = ("gains", "hover")
_VERSION = re.compile(r"^v(\d+)$")
_ID_SCHEME = b"cfrl-version-id-v1\n"
DIR_MODE = 0o755
FILE_MODE = 0o644
"""Versions are shared read-only data: the modes of a normal checkout, not mkdtemp's 0700."""


def policies_root() -> Path:
    """The ``policies/`` folder: ``$CFRL_POLICIES`` or ``./policies``."""
    return Path(os.environ.get("CFRL_POLICIES", "policies"))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def content_id(manifest_bytes: bytes, files: dict[str, str]) -> str:
    """The version id: ``sha256:`` + sha256 over a scheme tag, the manifest's sha256 and each
    listed file's path and sha256 in sorted order.  The manifest already lists the file
    hashes; they are hashed in again so the id stands on the files even if a later manifest
    format stops listing them."""
    h = hashlib.sha256(_ID_SCHEME)
    h.update(f"{MANIFEST}\0{hashlib.sha256(manifest_bytes).hexdigest()}\n".encode())
    for rel in sorted(files):
        h.update(f"{rel}\0{files[rel]}\n".encode())
    return "sha256:" + h.hexdigest()


def short_id(vid: str) -> str:
    """``sha256:`` and the first 12 hex digits, for tables on a terminal."""
    return vid[: len("sha256:") + 12]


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


def _safe_rel(rel: Any, where: Path) -> str:
    """``rel`` as a relative POSIX path that stays inside the version folder, or refuse."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel:
        raise ArtifactError(f"{where}: {rel!r} is not a plain relative file name")
    p = PurePosixPath(rel)
    if p.is_absolute() or ".." in p.parts or str(p) != rel or rel in (MANIFEST, ID_FILE):
        raise ArtifactError(f"{where}: {rel!r} leaves the version folder or is not a plain file name")
    return rel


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
            target = tmp / _safe_rel(rel, final)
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
    return Version(kind=kind, name=name, path=final, manifest=full, id=vid)


def _folder_files(path: Path) -> set[str]:
    """Every regular file under ``path`` as a relative POSIX path; refuse links and oddities."""
    found: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(path, followlinks=False):
        here = Path(dirpath)
        for n in [*dirnames, *filenames]:
            p = here / n
            rel = p.relative_to(path).as_posix()
            st = os.lstat(p)
            if stat.S_ISLNK(st.st_mode):
                raise ArtifactError(f"{path}: {rel} is a symbolic link (a version holds only its own files)")
            if n in filenames:
                if not stat.S_ISREG(st.st_mode):
                    raise ArtifactError(f"{path}: {rel} is not a regular file")
                found.add(rel)
    return found


def read_manifest(path: Path) -> tuple[bytes, dict[str, Any]]:
    """The manifest's bytes and its parsed content (not yet verified)."""
    mpath = path / MANIFEST
    if mpath.is_symlink():
        raise ArtifactError(f"{path}: {MANIFEST} is a symbolic link")
    if not mpath.is_file():
        raise ArtifactError(f"{path}: no {MANIFEST}")
    raw = mpath.read_bytes()
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{mpath}: manifest is not valid JSON") from exc
    if not isinstance(manifest, dict):
        raise ArtifactError(f"{mpath}: manifest is not a JSON object")
    return raw, manifest


def verify(path: Path) -> dict[str, Any]:
    """Check a version folder against its manifest and id; return the manifest."""
    return verify_version(path)[0]


def verify_version(path: Path) -> tuple[dict[str, Any], str]:
    """Check a version folder completely (see the module docstring); ``(manifest, id)``."""
    if not path.is_dir():
        raise ArtifactError(f"{path} is not a folder")
    present = _folder_files(path)
    raw, manifest = read_manifest(path)
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise ArtifactError(f"{path / MANIFEST}: manifest lists no files")
    for rel, want in files.items():
        _safe_rel(rel, path)
        if rel not in present:
            raise ArtifactError(f"{path}: {rel} is missing")
        if not isinstance(want, str):
            raise ArtifactError(f"{path / MANIFEST}: the sha256 of {rel} is not a string")
        got = sha256_file(path / rel)
        if got != want:
            raise ArtifactError(
                f"{path}: {rel} fails its sha256 check (manifest {want[:12]}…, file {got[:12]}…)"
            )
    unlisted = sorted(present - set(files) - {MANIFEST, ID_FILE})
    if unlisted:
        raise ArtifactError(f"{path}: {unlisted[0]} is not listed in the manifest "
                            "(every file of a version is hashed)")
    if ID_FILE not in present:
        raise ArtifactError(f"{path}: no {ID_FILE} (the version id); a version written before ids "
                            "can be sealed with scripts/seal_versions.py")
    recorded = (path / ID_FILE).read_text(encoding="utf-8", errors="replace").strip()
    vid = content_id(raw, files)
    if recorded != vid:
        raise ArtifactError(f"{path}: {MANIFEST} was changed after the version was written "
                            f"(its id is {short_id(vid)}…, {ID_FILE} records {recorded[:19]}…)")
    return manifest, vid


def resolve(kind: str, spec: str, root: Path | None = None) -> Version:
    """A verified version from ``vN``, ``latest``, a version id (``sha256:`` + at least 8 hex
    digits, unique) or a folder path."""
    if spec == "latest":
        names = list_versions(kind, root)
        if not names:
            raise ArtifactError(f"no {kind} versions under {_kind_dir(kind, root)}")
        spec = names[-1]
    if spec.startswith("sha256:"):
        return _by_id(kind, spec, root)
    if _VERSION.match(spec):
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

    if spec is not None and (spec == "latest" or _VERSION.match(spec) or spec.startswith("sha256:")
                             or (Path(spec) / MANIFEST).is_file()):
        v = resolve("gains", spec, root)
        gs = load_version_gains(v)
        return GainsRef(f"gains/{v.name}", gs, gs.sha256(), v.id, _extra_params(v))
    ident, gs = g.resolve(spec)
    return GainsRef(ident, gs, gs.sha256(), None)


def resolve_gains(spec: str | None, root: Path | None = None) -> tuple[str, Any, str]:
    """``(id, MellingerGains, sha256 of the values)``; see :func:`resolve_gains_ref`."""
    r = resolve_gains_ref(spec, root)
    return r.ident, r.gains, r.sha256
