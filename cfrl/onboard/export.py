"""``cfrl policies export VERSION --onboard DIR``: a stored low-level policy as a firmware app."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError, OutputError
from cfrl.onboard.app import app_files
from cfrl.onboard.policy_c import APPROACHES
from cfrl.rl.common.registry import resolve
from cfrl.rl.hover.lowlevel_policy import is_lowlevel, policy_from_version


def export_onboard(version: str, out_dir: Path, overwrite: bool = False,
                   root: Path | None = None) -> dict[str, Any]:
    """Write the app of hover ``version`` into ``out_dir``; returns what was written.

    A non-empty ``out_dir`` is refused unless ``overwrite``; then the app's files are written
    over the old ones and nothing else in the folder is touched (it may be the user's)."""
    v = resolve("hover", version, root)
    if not is_lowlevel(v.manifest):
        raise ConfigError(f"hover {v.name} is a {v.manifest.get('approach', 'closed-loop')} policy: only "
                          f"low-level policies ({', '.join(APPROACHES)}) export onboard")
    policy = policy_from_version(v)
    if policy.approach not in APPROACHES:
        raise ConfigError(f"hover {v.name} is a {policy.approach} policy: only low-level policies "
                          f"({', '.join(APPROACHES)}) export onboard")
    files = app_files(policy)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputError(f"{out} is not empty (--overwrite to write the app over it)")
    written = []
    try:
        for rel, text in files.items():
            p = out / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            data = text.encode()
            p.write_bytes(data)
            written.append({"path": rel, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()})
    except OSError as exc:
        raise OutputError(f"writing the app into {out}: {exc}") from exc
    return {"version": v.name, "id": v.id, "approach": policy.approach, "control_hz": policy.control_hz,
            "dir": str(out), "files": written}
