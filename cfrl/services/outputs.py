"""Output paths: checked before the work starts, written whole or not at all.

A flight that takes 22 s and then cannot write its plot has wasted the flight; so every job
calls :func:`check_output` for each path it will write *before* connecting or training, and
writes files with :func:`write_atomic` (a temporary file beside the target, then one rename),
so an interrupted or failing write leaves the old file or none, never half of one.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

from cfrl.errors import OutputError


def _reason(exc: OSError) -> str:
    return exc.strerror or exc.__class__.__name__


def _existing_ancestor(path: Path) -> Path:
    p = path.parent
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output(path: str | Path | None, what: str, *, overwrite: bool = True) -> Path | None:
    """``path`` if a file can be written there, else :class:`OutputError` naming it.

    Refused: a folder, a device or other non-regular file (``/dev/null`` excepted), a place
    where no file can be created (``/proc``, read-only, no permission), and, with
    ``overwrite=False`` (a flight log: an earlier flight is not replaced without a word), a
    file that exists.  Nothing is left behind by the check: a probe file is created beside
    the target and removed."""
    if path is None:
        return None
    p = Path(path)
    if str(p) in ("", "."):
        raise OutputError(f"{what}: an empty path")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot be written ({_reason(exc)})") from exc
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{what} {p} is a folder; give a file name")
        if not stat.S_ISREG(st.st_mode):
            if os.path.realpath(p) == os.devnull:
                return p
            raise OutputError(f"{what} {p} is not a regular file (a device or a pipe)")
        if not overwrite:
            raise OutputError(f"{what} {p} already exists; give another path, or --overwrite to replace it")
    base = _existing_ancestor(p)
    _probe(base, p, what)
    if st is not None and not os.access(p, os.W_OK):
        raise OutputError(f"{what} {p}: the file is read-only")
    return p


def _probe(base: Path, p: Path, what: str) -> None:
    """OutputError unless a file can be created (and removed) in the folder ``base``, where
    ``p`` will be written."""
    if not base.is_dir():
        raise OutputError(f"{what} {p}: {base} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".cfrl-probe-", dir=base)
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot create a file in {base} ({_reason(exc)})") from exc
    os.close(fd)
    os.unlink(probe)


def write_atomic(path: str | Path, data: bytes | str, what: str) -> Path:
    """Write ``data`` to ``path`` whole: a temporary file in the same folder, flushed, then
    renamed over the target (``/dev/null`` is written directly)."""
    p = Path(path)
    blob = data.encode() if isinstance(data, str) else data
    if os.path.realpath(p) == os.devnull:
        return p
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot be written ({_reason(exc)})") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
    except OSError as exc:
        os.unlink(tmp) if os.path.exists(tmp) else None
        raise OutputError(f"{what} {p}: cannot be written ({_reason(exc)})") from exc
    except BaseException:
        os.unlink(tmp) if os.path.exists(tmp) else None
        raise
    return p


def write_with(path: str | Path, writer: Callable[[Path], object], what: str) -> Path:
    """Let ``writer`` (e.g. matplotlib's savefig) write a temporary file, then rename it to
    ``path``; an OSError becomes :class:`OutputError` and nothing is left."""
    p = Path(path)
    if os.path.realpath(p) == os.devnull:
        return p
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot be written ({_reason(exc)})") from exc
    tmp = p.with_name(f".{p.stem}.{os.getpid()}.tmp{p.suffix}")
    try:
        writer(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{what} {p}: cannot be written ({_reason(exc)})") from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


def check_folder(path: str | Path, what: str) -> Path:
    """``path`` if files can be created in it (or in the folder it would be made in), else
    :class:`OutputError`; e.g. the ``policies/`` folder a training run writes its version to,
    checked before the training starts."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {p} is not a folder")
    base = p if p.is_dir() else _existing_ancestor(p)
    _probe(base, p, what)
    return p
