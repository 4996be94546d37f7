"""What one version folder is, its content id, and the check of a folder against both.

A version is ``policies/<kind>/vN/`` (:mod:`cfrl.rl.common.registry` lists, resolves and
writes them).  Every version folder holds ``manifest.json`` with, among what its writer adds,
``files``: ``{relative path: sha256}`` for every other file in the folder, and
``version.sha256``: the version id, a sha256 over the manifest's bytes and every listed file
(see :func:`content_id`).  :func:`verify` checks all of it before anything is used, so a
tampered or half-written version is refused with the file named:

- a listed file that is missing, or whose sha256 differs;
- a file in the folder that the manifest does not list (nothing is read unhashed);
- a symbolic link anywhere in the folder, or a listed path that leaves the folder
  (absolute, ``..``);
- a manifest whose bytes no longer give the recorded id (an edited ``config.env``, an entry
  dropped from ``files``).

The id alone does not stop an edit resealed by someone who knows the scheme; the pins
(:mod:`cfrl.rl.common.pinning`) do.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
from pathlib import Path, PurePosixPath
from typing import Any

from cfrl.errors import ArtifactError

MANIFEST = "manifest.json"
ID_FILE = "version.sha256"
"""``sha256:<hex>`` and a newline: the version's id, written last."""
KINDS = ("gains", "hover")
VERSION_NAME = re.compile(r"^v(\d+)$")
"""A version folder's name: ``v`` and its number (``v1``, ``v2`` …)."""
_ID_SCHEME = b"cfrl-version-id-v1\n"
DIR_MODE = 0o755
FILE_MODE = 0o644
"""Versions are shared read-only data: the modes of a normal checkout, not mkdtemp's 0700."""
VERSION_ID = re.compile(r"^sha256:[0-9a-f]{64}$")
"""A whole version id, as ``version.sha256`` and a pins file record it."""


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


def safe_rel(rel: Any, where: Path) -> str:
    """``rel`` as a relative POSIX path that stays inside the version folder, or refuse."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel:
        raise ArtifactError(f"{where}: {rel!r} is not a plain relative file name")
    p = PurePosixPath(rel)
    if p.is_absolute() or ".." in p.parts or str(p) != rel or rel in (MANIFEST, ID_FILE):
        raise ArtifactError(f"{where}: {rel!r} leaves the version folder or is not a plain file name")
    return rel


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
        safe_rel(rel, path)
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
    recorded = _recorded_id(path)
    vid = content_id(raw, files)
    if recorded != vid:
        raise ArtifactError(f"{path}: {MANIFEST} was changed after the version was written, or "
                            f"{ID_FILE} was (the manifest gives {short_id(vid)}…, {ID_FILE} records "
                            f"{short_id(recorded)}…)")
    return manifest, vid


def _recorded_id(path: Path) -> str:
    """The id in ``version.sha256``: ``sha256:`` and 64 hex digits and a newline, or refuse
    naming that file (its bytes are not printed: they may be anything)."""
    with open(path / ID_FILE, "rb") as fh:
        raw = fh.read(200)
    text = raw.decode("ascii", errors="replace").strip()
    if not VERSION_ID.match(text):
        raise ArtifactError(f"{path}: {ID_FILE} is damaged ({len(raw)}{'+' if len(raw) == 200 else ''} "
                            "bytes; it holds the version id, sha256: and 64 lowercase hex digits); "
                            "restore it from the version's source")
    return text
