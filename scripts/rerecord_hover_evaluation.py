"""Re-record a shipped hover version's evaluation with today's inference.

A version's manifest records the evaluation that judged it (``evaluation.episodes``: the
training start and [3, 3, 3]). When inference changes after a version was made (hover
v1-v3 were evaluated before float64 inference, d604f0b), the recorded figures no longer come
out of ``cfrl eval hover``. This script flies the evaluation again through the project's own
code path (``cfrl.services.hover.rerun_recorded_evaluation``: the shipped weights loaded as
``cfrl hover`` loads them), replaces ``evaluation``'s episodes and verdict, keeps the old ones
under ``evaluation.superseded`` with the reason, and re-seals the version (its files are
unchanged; only the manifest and its id change).

Usage: .venv/bin/python scripts/rerecord_hover_evaluation.py v1 [v2 ...] --why "..."

The re-sealed version has a new id, so its pins no longer hold: run
``scripts/pin_shipped.py`` afterwards (it re-pins the package and ``policies/pins.json``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

from cfrl.rl.common import artifact, registry
from cfrl.services.hover import rerun_recorded_evaluation


def rerecord(name: str, why: str, root: Path) -> Path:
    version = registry.resolve("hover", name, root)
    new = rerun_recorded_evaluation(name, root)
    manifest = dict(version.manifest)
    old = dict(manifest.get("evaluation") or {})
    superseded = old.pop("superseded", [])
    keep = {k: v for k, v in old.items() if k != "training_evaluation"}
    manifest["evaluation"] = {**old, **new, "superseded": [*superseded, {
        "replaced_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "why": why, **keep}]}
    path = version.path / artifact.MANIFEST
    data = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
    path.write_bytes(data)
    (version.path / artifact.ID_FILE).write_text(artifact.content_id(data, manifest["files"]) + "\n")
    artifact.verify(version.path)
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("versions", nargs="+")
    ap.add_argument("--why", required=True)
    ap.add_argument("--root", type=Path, default=registry.policies_root())
    args = ap.parse_args()
    for name in args.versions:
        path = rerecord(name, args.why, args.root)
        ev = json.loads(path.read_text())["evaluation"]
        print(name, [(e["start"], round(e["final_distance_m"], 6)) for e in ev["episodes"]],
              "converged" if ev["converged"] else "not converged")
    return 0


if __name__ == "__main__":
    sys.exit(main())
