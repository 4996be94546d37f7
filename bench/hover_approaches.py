"""The report's Training Summary table, re-measured here: one row per approach.

Each approach trains with its ``fast`` preset under a stated budget (timesteps and wall
time); the row gives the timesteps used, the wall time, the expected reward per step of the
final deterministic episode from the training start (the report's metric), the final
distances from that start and from the unseen [3, 3, 3], and whether the issue's targets
were met (< 5 cm and < 10 cm).  Versions go to a temporary folder unless ``--ship`` writes
them under ``$CFRL_POLICIES`` / ``./policies``.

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

from cfrl.rl.hover_config import APPROACHES
from cfrl.rl.hover_train_config import preset
from cfrl.services.hover import train_hover_job

# Wall-time budgets, s: the targets (closed-loop under 2 minutes, pure RL aiming
# under 10), the same 10 minutes for open-loop and 2 for the closed-loop discrete variant.
BUDGET_S = {"closed-loop": 120.0, "discrete": 120.0, "open-loop": 600.0, "pure-rl": 600.0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--approaches", nargs="+", default=list(APPROACHES), choices=APPROACHES)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default="fast", choices=("fast", "report"),
                    help="report: the report's setup (one env, 100 000 timesteps) under the same "
                         "wall budgets, to measure how far it gets")
    ap.add_argument("--ship", action="store_true", help="write the versions under policies/")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    tmp = None if args.ship else tempfile.TemporaryDirectory(prefix="cfrl-bench-")
    root = None if tmp is None else Path(tmp.name)
    rows = []
    for approach in args.approaches:
        _, cfg = preset(args.config, approach)
        budget = BUDGET_S[approach]
        s = train_hover_job(approach=approach, config=args.config, seed=args.seed, root=root,
                            overrides={"max_wall_s": budget})
        origin, unseen = s["evaluation"]
        rows.append({"approach": approach, "config": args.config, "timesteps": s["timesteps"],
                     "timestep_budget": cfg.timesteps, "job_wall_s": round(s["job_wall_time_s"], 1),
                     "wall_s": round(s["wall_time_s"], 1), "wall_budget_s": budget,
                     "reward_per_step": round(origin["reward_per_step"], 4),
                     "final_distance_start_m": round(origin["final_distance_m"], 4),
                     "final_distance_333_m": round(unseen["final_distance_m"], 4),
                     "time_to_reach_s": origin["time_to_reach_s"],
                     "early_stop": s["training_converged"], "converged": s["converged"],
                     "version": s["version"] if args.ship else None})
        print(f"{approach}: {rows[-1]}", file=sys.stderr, flush=True)
    load_after = os.getloadavg()
    if tmp is not None:
        tmp.cleanup()
    if args.json:
        print(json.dumps({"rows": rows, "loadavg_before": load_before, "loadavg_after": load_after,
                          "cpus": os.cpu_count()}, indent=2))
        return 0
    head = ("approach", "config", "timesteps", "train wall [s]", "job wall [s]", "reward/step",
            "final [cm]", "from 3,3,3 [cm]", "converged", "budget")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for r in rows:
        print(" | ".join([r["approach"], r["config"], f"{r['timesteps']}", f"{r['wall_s']:.1f}",
                          f"{r['job_wall_s']:.1f}",
                          f"{r['reward_per_step']:.4f}", f"{100 * r['final_distance_start_m']:.1f}",
                          f"{100 * r['final_distance_333_m']:.1f}", "yes" if r["converged"] else "no",
                          f"{r['timestep_budget']} steps / {r['wall_budget_s']:.0f} s"]))
    print(f"\nload average before {load_before[0]:.2f}, after {load_after[0]:.2f} on {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
