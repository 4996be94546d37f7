"""The shipped hover policies across populations around a model.

``cfrl eval hover --policy vN --model NAME --randomize --members 20`` for the shipped
closed-loop versions (v1, v2) and low-level ones (v5 rates, v6 pure-rl) on the report's CF2X
and on the identified NanoBench model
(:func:`cfrl.services.hover_population.eval_hover_population_job`), and the reason the
closed-loop ones end on the floor there: the firmware Mellinger's steady z sag under a fixed setpoint on
the identified model itself (its battery, compensation and drag on the kernel), against the
closed-loop action's 5 cm reach.  Written to ``bench/results/hover_population.json``.

Run: .venv/bin/python bench/hover_population.py [--members 20]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402


def z_sag(model: str, hold_s: float = 6.0, z_set: float = 0.5) -> dict[str, float]:
    """The nominal model hovering under a fixed position setpoint from hover: how far below
    it the firmware Mellinger (defaults) settles, m (mean of the last second)."""
    from cfrl.control.gains import FIRMWARE_DEFAULTS
    from cfrl.control.setpoint import Setpoint
    from cfrl.rl.hover.population_batch import EffectsLoop
    from cfrl.sim.models import load_named
    from cfrl.sim.state import hover_state

    named = load_named(model)
    loop = EffectsLoop(1, FIRMWARE_DEFAULTS, [named.model], [named.effects], 1)
    p0 = np.array([0.0, 0.0, z_set])
    st = hover_state(p0, named.model, 1)
    st.rpm[:] = named.model.hover_rpm
    loop.set_state(st)
    sp = Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3))
    steps = int(round(hold_s / loop.dt))
    z = np.empty(steps)
    for k in range(steps):
        loop.step(sp)
        z[k] = loop.state().pos[0, 2]
    last = z[-int(round(1.0 / loop.dt)):]
    return {"setpoint_z_m": z_set, "hold_s": hold_s, "sag_m": float(z_set - last.mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=20)
    args = ap.parse_args()
    load = os.getloadavg()
    from cfrl.services.hover_population import eval_hover_population_job

    runs: dict[str, dict] = {}
    for policy in ("v1", "v2", "v5", "v6"):
        for model in ("cf2x", "nanobench-cf21-id"):
            t0 = time.perf_counter()
            s = eval_hover_population_job(policy, model, randomize=True, members=args.members)
            ev = s["population"]
            runs[f"{policy}_{model}"] = {"policy": policy, "approach": s["approach"], "model": model,
                                         "wall_s": time.perf_counter() - t0, **ev}
            for r in ev["results"]:
                f = r["final_distance_m"]
                print(f"{policy} on {model} from {r['start']}: unstable "
                      f"{100 * r['unstable_fraction']:.0f} %, final median {f['median']}, "
                      f"worst 10 % {f['worst10']}", flush=True)
    sag = {m: z_sag(m) for m in ("cf2x", "nanobench-cf21-id")}
    print("z sag under a fixed setpoint:", sag)
    path = write_result("hover_population", {"members": args.members, "action_scale_m": 0.05,
                                             "runs": runs, "z_sag": sag}, load)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
