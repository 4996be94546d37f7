"""Closed-loop simulation speed: firmware Mellinger + physics at 500 Hz.

Prints single-drone control steps/s on each backend and batched numpy drone-steps/s for
N = 1024 (targets: pybullet ≥ 10 000 steps/s, batched ≥ 1 000 000 drone-steps/s on 2 cores).
Run: .venv/bin/python bench/sim_speed.py [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.trajectories import Helix
from cfrl.sim.closed_loop import fly, fly_batch


def best_of(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--n", type=int, default=1024)
    args = ap.parse_args()
    helix = Helix(duration=4.0)
    steps = int(4.0 / 0.002)
    rows = {}
    for backend in ("pybullet", "numpy"):
        wall = best_of(lambda b=backend: fly(helix, FIRMWARE_DEFAULTS, backend=b))
        rows[f"single_{backend}_steps_per_s"] = steps / wall
    short = Helix(duration=1.0)
    wall = best_of(lambda: fly_batch(short, FIRMWARE_DEFAULTS, args.n, record=False))
    rows[f"batch_numpy_n{args.n}_drone_steps_per_s"] = args.n * 500 / wall
    rows["load_avg_1min"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"single drone, pybullet : {rows['single_pybullet_steps_per_s']:>12,.0f} steps/s (target 10,000)")
    print(f"single drone, numpy    : {rows['single_numpy_steps_per_s']:>12,.0f} steps/s")
    key = f"batch_numpy_n{args.n}_drone_steps_per_s"
    print(f"batched numpy, N={args.n}: {rows[key]:>12,.0f} drone-steps/s (target 1,000,000)")
    print(f"(1-min load average while measuring: {rows['load_avg_1min']:.2f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
