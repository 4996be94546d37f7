"""Write the version id (``version.sha256``) of versions made before ids existed.

A version is sealed only if every file its manifest lists is present with the listed sha256,
nothing unlisted or linked is in the folder and (for gains) ``gains.json`` gives the recorded
``gains_sha256``: sealing records what is there, it does not bless an edit.  The manifest's
bytes, the weights and the gains are not touched; modes are set to 0755/0644.  A version
sealed here is pinned in ``ROOT/pins.json`` as ``write_version`` pins a new one (for the
shipped ``policies/``, run ``scripts/pin_shipped.py`` afterwards to pin it in the package).

    .venv/bin/python scripts/seal_versions.py [ROOT]    # default: ./policies
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from cfrl.errors import ArtifactError
from cfrl.rl.common import artifact, pinning, registry


def seal(path: Path, kind: str) -> str:
    """Seal one version folder; return its id."""
    if (path / artifact.ID_FILE).exists():
        return registry.resolve(kind, str(path)).id
    raw, manifest = artifact.read_manifest(path)
    files = manifest.get("files") or {}
    (path / artifact.ID_FILE).write_text(artifact.content_id(raw, files) + "\n")
    try:
        v = registry.resolve(kind, str(path))  # every check, now with the id in place
        if kind == "gains":
            registry.load_version_gains(v)
    except ArtifactError:
        (path / artifact.ID_FILE).unlink()
        raise
    os.chmod(path, artifact.DIR_MODE)
    for f in path.rglob("*"):
        os.chmod(f, artifact.DIR_MODE if f.is_dir() else artifact.FILE_MODE)
    pinning.pin_version(path.parent.parent, kind, path.name, pinning.pin_entry(manifest, raw, v.id))
    return v.id


def main(argv: list[str]) -> int:
    root = Path(argv[0]) if argv else registry.policies_root()
    bad = 0
    for kind in artifact.KINDS:
        for name in registry.list_versions(kind, root):
            try:
                print(f"{kind}/{name}: {seal(root / kind / name, kind)}")
            except ArtifactError as exc:
                print(f"{kind}/{name}: not sealed: {exc}", file=sys.stderr)
                bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
