"""The shipped hover policies as docs/artifacts.md describes them: `cfrl eval hover` and `cfrl hover`.

For each shipped version, runs ``cfrl eval hover --policy vN --json`` (the fast simulation, from
the training start and from the unseen start [3, 3, 3]) and, for the closed- and open-loop
policies, flies ``cfrl hover --policy vN --uri sim://?deck=lighthouse --json`` (10 s through
the simulated Crazyflie behind CRTP, by estimate and by ground truth). Each command runs as a
fresh process, as an operator runs it. Writes ``bench/results/hover_shipped.json`` via
``results_io``.

Usage: .venv/bin/python bench/hover_shipped.py [--versions v1,v2,v3] [--fly v1,v3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _cfrl(args: list[str], env: dict[str, str]) -> dict:
    exe = Path(sys.executable).with_name("cfrl")
    proc = subprocess.run([str(exe), *args, "--json"], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"cfrl {' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()}")
    out = proc.stdout
    return json.loads(out[out.index("{"):])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--versions", default="v1,v2,v3")
    ap.add_argument("--fly", default="v1,v3")
    args = ap.parse_args()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="cfrl-bench-hover-") as tmp:
        env = {**os.environ, "CFRL_POLICIES": str(ROOT / "policies"),
               "CFRL_SIM_EEPROM": str(Path(tmp) / "eeprom.json")}
        env.pop("CFRL_URI", None)
        evals, flights = {}, {}
        for v in args.versions.split(","):
            s = _cfrl(["eval", "hover", "--policy", v], env)
            evals[v] = {k: s[k] for k in ("approach", "weights_sha256", "steps", "arrive_m", "results")}
            m = json.loads((ROOT / "policies" / "hover" / v / "manifest.json").read_text())
            # how the version was made, as its manifest records it (not measured here)
            evals[v]["made"] = {"config": m["config"]["name"], "seed": m["seed"], "timesteps": m["timesteps"],
                                "training_wall_s": m["wall_time_s"], "reproduce": m.get("reproduce")}
            by = {tuple(r["start"]): r for r in s["results"]}
            print(v, {st: round(100 * r["final_distance_m"], 2) for st, r in by.items()}, "cm")
        for v in [x for x in args.fly.split(",") if x]:
            s = _cfrl(["hover", "--policy", v, "--uri", "sim://?deck=lighthouse"], env)
            flights[v] = {k: s.get(k) for k in ("uri", "approach", "duration_s", "final_distance_m",
                                                 "truth_final_distance_m", "time_to_reach_s", "actions",
                                                 "ticks", "late_ticks", "rmse_m")}
            print(v, "sim://", round(100 * s["final_distance_m"], 2), "cm by estimate,",
                  round(100 * s["truth_final_distance_m"], 2), "cm by ground truth")
    print("wrote", write_result("hover_shipped", {"eval": evals, "sim_flights": flights}, load_before))
    return 0


if __name__ == "__main__":
    sys.exit(main())
