"""Pin the shipped versions: regenerate the package's pins from the repository's ``policies/``.

Each version under ``policies/gains`` and ``policies/hover`` is verified first (every file
against the manifest, the manifest against ``version.sha256``, a gain set's values against
its ``gains_sha256``); then its id, ``created_utc``, manifest sha256 and file hashes are
written to

- ``cfrl/rl/common/pins.json``: the package's pins (package data).  ``resolve`` refuses a
  version in the repository's ``policies/`` whose name is pinned there with another id, and
  a version anywhere that claims to be a shipped one (same kind and ``created_utc``) and is
  not it byte for byte: a resealed edit does not pass as the shipped version;
- ``policies/pins.json``: the same pins as the folder's own (what ``write_version`` keeps up
  to date in any lab's folder), so a copy of ``policies/`` carries them.

Run it after adding or re-recording a shipped version (``cfrl train hover``/``cfrl tune``
into ``policies/``, ``scripts/rerecord_hover_evaluation.py``), and commit both files::

    .venv/bin/python scripts/pin_shipped.py            # write both pins files
    .venv/bin/python scripts/pin_shipped.py --check    # exit 1 if they are out of date

Nothing is written when a version fails to verify (exit 1, the reason on stderr).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

# This checkout's package, whatever is installed: the pins go into the cfrl beside policies/.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cfrl.errors import ArtifactError  # noqa: E402
from cfrl.rl.common import artifact, pinning, registry  # noqa: E402

PACKAGE_ABOUT = ("The shipped versions (the repository's policies/), pinned: a version in "
                 "policies/ with a pinned name, or one anywhere with a pinned version's kind and "
                 "created_utc, must have the pinned id.  Regenerate with scripts/pin_shipped.py.")


def shipped_pins(root: Path) -> dict[str, dict[str, Any]]:
    """The pins of every version under ``root`` (verified); ArtifactError on the first bad one."""
    pins: dict[str, dict[str, Any]] = {}
    made: dict[tuple[str, str], str] = {}
    for kind in artifact.KINDS:
        for name in registry.list_versions(kind, root):
            path = root / kind / name
            manifest, vid = artifact.verify_version(path)
            if kind == "gains":
                registry.load_version_gains(registry.Version(kind, name, path, manifest, vid))
            if manifest.get("version") != name:
                raise ArtifactError(f"{path}: the manifest says version {manifest.get('version')!r}")
            raw, _ = artifact.read_manifest(path)
            entry = pinning.pin_entry(manifest, raw, vid)
            when = entry["created_utc"]
            if not isinstance(when, str):
                raise ArtifactError(f"{path}: a shipped version needs its created_utc")
            if (kind, when) in made:
                raise ArtifactError(f"{path}: created_utc {when} is also {made[kind, when]}'s; "
                                    "a shipped version is recognised by it")
            made[kind, when] = f"{kind}/{name}"
            pins[f"{kind}/{name}"] = entry
    return pins


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=pinning.REPO_POLICIES,
                    help="the shipped policies folder (default: the repository's)")
    ap.add_argument("--check", action="store_true", help="only check that both files are up to date")
    args = ap.parse_args(argv)
    try:
        pins = shipped_pins(args.root)
    except ArtifactError as exc:
        print(f"not pinned: {exc}", file=sys.stderr)
        return 1
    targets = [(pinning.PACKAGE_PINS, PACKAGE_ABOUT),
               (args.root / pinning.PINS_FILE, pinning.LAB_PINS_ABOUT)]
    if args.check:
        stale = [str(p) for p, about in targets
                 if not p.is_file() or p.read_bytes() != pinning.pins_document(pins, about)]
        for p in stale:
            print(f"{p} is out of date: run scripts/pin_shipped.py", file=sys.stderr)
        return 1 if stale else 0
    for path, about in targets:
        pinning.write_pins(path, pins, about)
    for key, e in sorted(pins.items()):
        print(f"{key}: {e['id']}")
    print(f"pinned {len(pins)} versions in {pinning.PACKAGE_PINS} and {args.root / pinning.PINS_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
