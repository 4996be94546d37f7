"""The hover command a low-level policy is centred on, as measured at take-off, and where that
leaves the policy: the current recipe (:data:`cfrl.flight.lowlevel_loop.MEASURE`, the mean of
3 s after a 1 s settle) beside the first one (the median of 0.6 s right after the climb), the
two flown in turn on the same host so that they share its load.

Each flight is ``cfrl hover`` (in-process, through cflib) of a rates version trained on
``nanobench-cf21-fwcal`` on ``sim://?deck=lighthouse&model=nanobench-cf21-fwcal``: the
measured command against the model's trim (the thrust curve solved for its weight,
:func:`cfrl.sim.trim.hover_command`), the final distance (estimate and ground truth) and the
simulated drone's own lateness.  Writes ``bench/results/hover_measure.json``.

    .venv/bin/python bench/hover_measure.py --policy v10 --flights 5
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path
from typing import Any

from results_io import write_result

import cfrl.flight.lowlevel_loop as lowlevel
from cfrl.flight.lowlevel_loop import HoverMeasure

ROOT = Path(__file__).resolve().parents[1]
MODEL = "nanobench-cf21-fwcal"
URI = f"sim://?deck=lighthouse&model={MODEL}"
RECIPES = {"current": lowlevel.MEASURE, "first": HoverMeasure(settle_s=0.0, window_s=0.6, statistic="median")}


def fly(policy: str, recipe: HoverMeasure, trim: float) -> dict[str, Any]:
    from cfrl.services.hover_flight import hover

    lowlevel.MEASURE = recipe
    try:
        # tolerance 1 m: the bench reads the distance; the 5 cm verdict is recomputed below
        s = hover(policy=policy, uri=URI, tolerance=1.0).summary
    finally:
        lowlevel.MEASURE = RECIPES["current"]
    measured = float(s["hover_command_pwm"]["measured"])
    return {"measured_pwm": measured, "offset_pwm": measured - trim,
            "final_distance_m": s["final_distance_m"], "truth_final_distance_m": s["truth_final_distance_m"],
            "within_5cm": s["final_distance_m"] <= 0.05, "sim_realtime": s["sim_realtime"]}


def summary(flights: list[dict[str, Any]]) -> dict[str, Any]:
    off = [abs(f["offset_pwm"]) for f in flights]
    d = [f["final_distance_m"] for f in flights]
    return {"max_abs_offset_pwm": max(off), "median_abs_offset_pwm": statistics.median(off),
            "max_final_distance_m": max(d), "median_final_distance_m": statistics.median(d),
            "within_5cm": sum(f["within_5cm"] for f in flights), "flights": len(flights)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="v10", help="a rates version trained on the fwcal model")
    ap.add_argument("--flights", type=int, default=5, help="flights per recipe")
    a = ap.parse_args()
    os.environ.setdefault("CFRL_POLICIES", str(ROOT / "policies"))
    from cfrl.rl.hover.lowlevel_population import hover_command
    from cfrl.sim.models import load_named

    named = load_named(MODEL)
    trim = hover_command("rates", named.model, named.effects)
    load = os.getloadavg()
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in RECIPES}
    for i in range(a.flights):
        for name, recipe in RECIPES.items():
            runs[name].append(fly(a.policy, recipe, trim))
            f = runs[name][-1]
            print(f"{i + 1}/{a.flights} {name}: {f['measured_pwm']:.0f} counts ({f['offset_pwm']:+.0f}), "
                  f"final {100 * f['final_distance_m']:.1f} cm", flush=True)
    result = {"policy": a.policy, "model": MODEL, "uri": URI, "trim_pwm": trim,
              "recipes": {name: {"settle_s": r.settle_s, "window_s": r.window_s, "statistic": r.statistic,
                                 "summary": summary(runs[name]), "flights": runs[name]}
                          for name, r in RECIPES.items()}}
    print(f"wrote {write_result('hover_measure', result, load)}")


if __name__ == "__main__":
    main()
