"""A folder's contents as a comparable value: tests of bad input check that nothing was written."""

from __future__ import annotations

import hashlib
from pathlib import Path


def tree_state(w: Path) -> dict[str, str]:
    """Every file under ``w`` by relative path with its sha256, every folder with ``/``."""
    out = {}
    for p in sorted(w.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(w))] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif p.is_dir():
            out[str(p.relative_to(w)) + "/"] = ""
    return out
