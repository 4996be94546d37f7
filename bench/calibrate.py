"""Wall time of ``cfrl sim calibrate`` over the five shared real flights.

Runs the calibration job (``cfrl.services.realdata.calibrate``: every candidate model flies
every flight's setpoints on the closed-loop kernel, one batch per flight with per-drone model
constants, the Mellinger and the PID compiled: :mod:`cfrl.sim.fused`) into a temporary
policies folder and records the wall and CPU time, the fitted values and the objective before
and after in ``bench/results/calibrate.json`` (target: <= 120 s).

Run: PYTHONPATH=. .venv/bin/python bench/calibrate.py [--rounds 4 --points 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_io import write_result  # noqa: E402

from cfrl.realdata.paths import real_flights_dir  # noqa: E402
from cfrl.services.realdata import calibrate  # noqa: E402
from cfrl.sim import fused  # noqa: E402

FLIGHTS = ("nanobench_B2_circle_slow_rep1.csv", "nanobench_B5_helix_slow_rep1.csv",
           "nanobench_B2_circle_fast_rep2.csv", "nanobench_B5_helix_fast_rep1.csv",
           "nanobench_B9_trefoil_fast_rep12.csv")
TARGET_S = 120.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=4, help="as cfrl sim calibrate (default 4)")
    ap.add_argument("--points", type=int, default=5, help="as cfrl sim calibrate (default 5)")
    args = ap.parse_args()
    paths = [real_flights_dir() / f for f in FLIGHTS]
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["CFRL_POLICIES"] = tmp
        t0, c0 = time.perf_counter(), time.process_time()
        rep = calibrate(paths, "bench-calibrate", rounds=args.rounds, points=args.points)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = rep.summary
    data = {"flights": list(FLIGHTS), "rounds": args.rounds, "points": args.points,
            "wall_s": wall, "cpu_s": cpu, "target_s": TARGET_S, "compiled": fused.AVAILABLE,
            "values": s["values"],
            "path_rms_3d_m": [{"flight": r["flight"], "before": r["before"]["path_rms_3d_m"],
                               "after": r["after"]["path_rms_3d_m"]} for r in s["fitted"]],
            "evaluations": s["evaluations"]}
    path = write_result("calibrate", data, load_before=load_before)
    print(f"calibration over {len(FLIGHTS)} flights: {wall:.1f} s, {cpu:.1f} s CPU "
          f"(target {TARGET_S:.0f} s) -> {path}")


if __name__ == "__main__":
    main()
