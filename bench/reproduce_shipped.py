"""Remake the shipped versions from their recipes at this commit: which still give their bytes.

Runs ``cfrl policies reproduce VERSION --kind KIND --json`` for each shipped gain set and hover
policy (by default those whose recorded training took under ``--max-train-s``; ``--all`` for
every one, over an hour on 2 cores) and writes ``bench/results/reproduce.json``: per version the
verdict (identical / within tolerance / different / failed), the first difference, the quality
figures stored and remade, the software differences, and the wall time of the remake.

    .venv/bin/python bench/reproduce_shipped.py              # the versions that train in minutes
    .venv/bin/python bench/reproduce_shipped.py --all
    .venv/bin/python bench/reproduce_shipped.py --only gains/v1 hover/v9
    .venv/bin/python bench/reproduce_shipped.py --only hover/v2 --keep-into /tmp/remade
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any

from results_io import write_result

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"


def shipped() -> list[tuple[str, str, float | None]]:
    """(kind, version, recorded training wall s or None) of every version under policies/."""
    out = []
    for kind in ("gains", "hover"):
        for path in sorted((POLICIES / kind).glob("v*"), key=lambda p: int(p.name[1:])):
            m = json.loads((path / "manifest.json").read_text(encoding="utf-8"))
            wall = m.get("train_wall_s", m.get("wall_time_s"))
            out.append((kind, path.name, float(wall) if wall is not None else None))
    return out


def remake(kind: str, version: str, timeout_s: float, keep: Path | None = None) -> dict[str, Any]:
    t0 = time.perf_counter()
    extra = ["--keep", str(keep)] if keep is not None else []
    try:
        proc = subprocess.run([str(ROOT / ".venv" / "bin" / "cfrl"), "policies", "reproduce", version,
                               "--kind", kind, "--json", *extra], cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"verdict": "failed", "error": f"ran past {timeout_s:g} s", "wall_s": timeout_s}
    wall = time.perf_counter() - t0
    out = proc.stdout
    if "{" in out:
        d = json.loads(out[out.index("{"):])
        keep = ("verdict", "recipe", "recipe_source", "bytes_equal", "first_difference", "quality",
                "config_differences", "software_differences", "maths_dispatch", "remade_wall_s")
        return {**{k: d.get(k) for k in keep}, "exit_code": proc.returncode, "wall_s": wall}
    err = proc.stderr.strip().splitlines()
    return {"verdict": "failed", "exit_code": proc.returncode, "error": err[-1] if err else "",
            "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="every shipped version")
    ap.add_argument("--max-train-s", type=float, default=200.0,
                    help="remake the versions whose recorded training took less (default 200 s)")
    ap.add_argument("--only", nargs="*", default=None, help="KIND/VERSION, e.g. gains/v1 hover/v9")
    ap.add_argument("--timeout-s", type=float, default=3600.0)
    ap.add_argument("--keep-into", type=Path, default=None,
                    help="keep each remade version folder as DIR/KIND-VERSION (to ship a successor)")
    ap.add_argument("--update", action="store_true",
                    help="keep the other versions' entries of the existing reproduce.json")
    args = ap.parse_args()
    load_before = os.getloadavg()
    chosen = []
    for kind, version, wall in shipped():
        if args.only is not None:
            if f"{kind}/{version}" in args.only:
                chosen.append((kind, version, wall))
        elif args.all or wall is None or wall < args.max_train_s:
            chosen.append((kind, version, wall))
    results: dict[str, Any] = {}
    old = ROOT / "bench" / "results" / "reproduce.json"
    if args.update and old.is_file():
        results = json.loads(old.read_text(encoding="utf-8"))["versions"]
    for kind, version, wall in chosen:
        keep = args.keep_into / f"{kind}-{version}" if args.keep_into is not None else None
        r = remake(kind, version, args.timeout_s, keep)
        if keep is not None:
            r["kept"] = str(keep)
        r["recorded_train_wall_s"] = wall
        r["remade_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        results[f"{kind}/{version}"] = r
        print(f"{kind}/{version:4s} {r['verdict']:17s} {r.get('first_difference') or r.get('error') or ''}"
              f"  ({r['wall_s']:.0f} s)", flush=True)
    counts: dict[str, int] = {}
    for r in results.values():
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    path = write_result("reproduce", {"versions": results, "counts": counts,
                                      "selection": "all" if args.all else args.only or
                                      f"recorded training under {args.max_train_s:g} s",
                                      "updated": bool(args.update)},
                        load_before=load_before)
    print(f"{counts} -> {path}")


if __name__ == "__main__":
    main()
