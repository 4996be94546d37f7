"""The report's Training Summary table, re-measured here: one row per approach.

Each approach trains with its preset (``fast`` unless ``--config report``) under a stated
budget (timesteps and wall time); the row gives the timesteps used, the wall time, the
expected reward per step of the final deterministic episode from the training start (the
report's metric), the final distances from that start and from the unseen [3, 3, 3], and
whether the issue's targets were met (< 5 cm and < 10 cm).  "train wall" is the training
loop with its periodic evaluations; "job wall" adds the final evaluation and writing the
version.  Versions go to a temporary folder; ``--ship`` then copies the closed-loop one and
every other that converged under ``$CFRL_POLICIES`` / ``./policies`` (as new versions,
re-hashed by the registry).

    .venv/bin/python bench/hover_approaches.py                       # all four approaches
    .venv/bin/python bench/hover_approaches.py --approaches closed-loop --ship
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from cfrl.rl.common.artifact import MANIFEST
from cfrl.rl.common.registry import write_version
from cfrl.rl.hover.config import APPROACHES
from cfrl.rl.hover.train_config import preset
from cfrl.services.hover import train_hover_job

# Wall-time budgets, s: the targets (closed-loop under 2 minutes, pure RL aiming
# under 10), the same 10 minutes for open-loop and 2 for the closed-loop discrete variant.
BUDGET_S = {"closed-loop": 120.0, "discrete": 120.0, "open-loop": 600.0, "pure-rl": 600.0}


def ship(version_dir: Path) -> str:
    """Copy a version into the real policies root as its next version; return its name."""
    manifest = json.loads((version_dir / MANIFEST).read_text())
    files: dict[str, bytes | Path] = {rel: version_dir / rel for rel in manifest["files"]}
    for key in ("kind", "version", "files"):
        manifest.pop(key, None)
    return write_version("hover", files, manifest).name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--approaches", nargs="+", default=list(APPROACHES), choices=APPROACHES)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default="fast", choices=("fast", "report"),
                    help="report: the report's setup (one env, 100 000 timesteps) under the same "
                         "wall budgets, to measure how far it gets")
    ap.add_argument("--ship", action="store_true",
                    help="copy the closed-loop version and every converged one under policies/")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="cfrl-bench-") as tmp:
        for approach in args.approaches:
            _, cfg = preset(args.config, approach)
            budget = BUDGET_S[approach]
            s = train_hover_job(approach=approach, config=args.config, seed=args.seed, root=Path(tmp),
                                overrides={"max_wall_s": budget})
            origin, unseen = s["evaluation"]
            row = {"approach": approach, "config": args.config, "timesteps": s["timesteps"],
                   "timestep_budget": cfg.timesteps, "wall_s": round(s["wall_time_s"], 1),
                   "job_wall_s": round(s["job_wall_time_s"], 1), "wall_budget_s": budget,
                   "reward_per_step": round(origin["reward_per_step"], 4),
                   "final_distance_start_m": round(origin["final_distance_m"], 4),
                   "final_distance_333_m": round(unseen["final_distance_m"], 4),
                   "time_to_reach_s": origin["time_to_reach_s"],
                   "time_to_reach_333_s": unseen["time_to_reach_s"],
                   "early_stop": s["training_converged"], "converged": s["converged"], "version": None}
            if args.ship and (approach == "closed-loop" or s["converged"]):
                row["version"] = ship(Path(s["path"]))
            rows.append(row)
            print(f"{approach}: {row}", file=sys.stderr, flush=True)
    load_after = os.getloadavg()
    if args.json:
        print(json.dumps({"rows": rows, "loadavg_before": load_before, "loadavg_after": load_after,
                          "cpus": os.cpu_count()}, indent=2))
        return 0
    head = ("approach", "config", "timesteps", "train wall [s]", "job wall [s]", "reward/step",
            "final [cm]", "from 3,3,3 [cm]", "converged", "budget", "shipped")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for r in rows:
        print(" | ".join([r["approach"], r["config"], f"{r['timesteps']}", f"{r['wall_s']:.1f}",
                          f"{r['job_wall_s']:.1f}", f"{r['reward_per_step']:.4f}",
                          f"{100 * r['final_distance_start_m']:.1f}",
                          f"{100 * r['final_distance_333_m']:.1f}",
                          "yes" if r["converged"] else "no",
                          f"{r['timestep_budget']} steps / {r['wall_budget_s']:.0f} s", r["version"] or "—"]))
    print(f"\nload average before {load_before[0]:.2f}, after {load_after[0]:.2f} on {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
