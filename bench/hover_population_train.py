"""A closed-loop hover policy trained on a population around a model, judged across it.

Runs ``cfrl train hover --approach closed-loop --config fast --model NAME --randomize``
(:func:`cfrl.services.hover.train_hover_job`: TD3 with a fresh drone of the population every
episode, the periodic evaluations on the model itself) into a temporary policies folder for
each model, and records what its manifest holds: the training outcome, the report's
evaluation on the CF2X and the population evaluation (20 members, seed 0) in
``bench/results/hover_population_train.json``.

Run: .venv/bin/python bench/hover_population_train.py [--models cf2x,nanobench-cf21-id] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="cf2x,nanobench-cf21-id")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    load = os.getloadavg()
    from cfrl.services.hover import train_hover_job

    runs = {}
    for model in args.models.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            s = train_hover_job(approach="closed-loop", config="fast", seed=args.seed, root=Path(tmp),
                                model=model, randomize=True)
            m = json.loads((Path(s["path"]) / "manifest.json").read_text())
        runs[model] = {"reproduce": m["reproduce"], "timesteps": m["timesteps"],
                       "wall_time_s": m["wall_time_s"],
                       "training_converged": m["training_converged"],
                       "converged": m["evaluation"]["converged"],
                       "cf2x_final_distance_m": [e["final_distance_m"] for e in m["evaluation"]["episodes"]],
                       "sim_model": m["sim_model"], "population": m["population_evaluation"]}
        r0 = m["population_evaluation"]["results"][0]
        print(f"{model}: unstable {100 * r0['unstable_fraction']:.0f} % from the origin, final median "
              f"{r0['final_distance_m']['median']}", flush=True)
    path = write_result("hover_population_train", {"seed": args.seed, "runs": runs}, load)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
