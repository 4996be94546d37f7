"""``cfrl policies list`` and ``cfrl policies show``: what is stored under ``policies/``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cfrl.errors import ArtifactError, ConfigError
from cfrl.rl.common.artifact import KINDS
from cfrl.rl.common.registry import list_versions, policies_root, resolve


def _brief(kind: str, name: str, manifest: dict[str, Any], vid: str) -> dict[str, Any]:
    row: dict[str, Any] = {"kind": kind, "version": name, "id": vid, "valid": True,
                           "created_utc": manifest.get("created_utc")}
    if kind == "hover":
        ev = manifest.get("evaluation") or {}
        eps = ev.get("episodes") or []
        row.update({"approach": manifest.get("approach"),
                    "config": (manifest.get("config") or {}).get("name"),
                    "seed": manifest.get("seed"), "timesteps": manifest.get("timesteps"),
                    "wall_time_s": manifest.get("wall_time_s"), "converged": ev.get("converged"),
                    "final_distance_m": [e.get("final_distance_m") for e in eps]})
    return row


def list_policies_job(kind: str | None = None, root: Path | None = None) -> dict[str, Any]:
    """Every stored version (verified) of ``kind`` or of all kinds; a version that fails
    its checks is listed with ``valid: false`` and the reason, not hidden, and named in
    ``failed`` (the command then ends in an error, :func:`failed_versions_error`).  A
    policies folder that is a file is refused."""
    if kind is not None and kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
    rows = []
    for k in [kind] if kind else list(KINDS):
        for name in list_versions(k, root):
            try:
                v = resolve(k, name, root)
                rows.append(_brief(k, name, v.manifest, v.id))
            except ArtifactError as exc:
                rows.append({"kind": k, "version": name, "valid": False, "error": str(exc)})
    failed = [f"{r['kind']}/{r['version']}" for r in rows if not r["valid"]]
    return {"command": "policies list", "root": str(root or policies_root()), "versions": rows,
            "failed": failed}


def failed_versions_error(summary: dict[str, Any]) -> ArtifactError | None:
    """The one-line error a listing ends with when some version failed its checks (the
    listing itself says why, version by version); None when every version verified."""
    failed = summary.get("failed") or []
    if not failed:
        return None
    more = f" and {len(failed) - 3} more" if len(failed) > 3 else ""
    return ArtifactError(f"{len(failed)} of {len(summary['versions'])} versions under {summary['root']} "
                         f"failed their checks: {', '.join(failed[:3])}{more} (listed above)")


def show_policy_job(version: str, kind: str = "hover", root: Path | None = None) -> dict[str, Any]:
    """The verified manifest and id of one version (``vN``, ``latest``, an id or a folder)."""
    if kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
    v = resolve(kind, version, root)
    return {"command": "policies show", "kind": kind, "version": v.name, "path": str(v.path),
            "id": v.id, "verified": True, "manifest": v.manifest}


def export_onboard_job(version: str, onboard: Path, overwrite: bool = False,
                       root: Path | None = None) -> dict[str, Any]:
    """``cfrl policies export``: a low-level hover version as an out-of-tree firmware app."""
    from cfrl.onboard.export import export_onboard

    return {"command": "policies export", **export_onboard(version, onboard, overwrite, root)}
