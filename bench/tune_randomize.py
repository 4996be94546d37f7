"""A gain set tuned against a population around a calibrated model, judged across it.

Runs ``cfrl tune --sim --model NAME --randomize`` (:func:`cfrl.services.tune.tune_sim`: TD3
trains with a fresh drone of the population around the model every flight, then the tuned
set and the firmware defaults fly the report's helix across 100 drones around it) into a
temporary policies folder, and records the population evaluation from the version's
manifest in ``bench/results/tune_randomize.json``: median, worst 10 % and unstable fraction
of each set's 3D helix RMSE, and the share of drones on which the tuned set beats the
defaults (the bar: >= 90 %).  ``--from-version DIR`` records an existing version's manifest
instead of tuning again (its command line is in the record).

Beside it, ``every_draw``: the same set and the defaults across the same seed's population
with the hover-headroom rule off (``Spread(min_headroom=-1)``: every independent draw kept,
also those that cannot hover on full command, which no gain set can fly), so the effect of
that rule is in the record.

Run: .venv/bin/python bench/tune_randomize.py [--model nanobench-cf21-fwcal] [--seed 0]
     [--from-version policies/gains/v3] [--out tune_randomize]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="nanobench-cf21-fwcal")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from-version", type=Path, default=None)
    ap.add_argument("--out", default="tune_randomize", help="result file name (bench/results/OUT.json)")
    args = ap.parse_args()
    load = os.getloadavg()
    from cfrl.rl.common.registry import resolve_gains
    from cfrl.services.population import evaluate
    from cfrl.sim.effects import PWM_MAX, compensate
    from cfrl.sim.models import load_named
    from cfrl.sim.population import Spread, hover_headroom

    if args.from_version is None:
        from cfrl.services.tune import tune_sim

        with tempfile.TemporaryDirectory() as tmp:
            out = tune_sim(seed=args.seed, root=Path(tmp), model=args.model, randomize=True)
            manifest = json.loads((out.path / "manifest.json").read_text())
            gains = resolve_gains(str(out.path))[1]
            source = f"tune_sim(model={args.model!r}, randomize=True, seed={args.seed})"
    else:
        manifest = json.loads((args.from_version / "manifest.json").read_text())
        gains = resolve_gains(str(args.from_version))[1]
        source = (f"{args.from_version} made by cfrl tune --sim --model {manifest['model']} "
                  f"{'--randomize ' if manifest['randomize'] else ''}--seed {manifest['seed']}")
    p = manifest["population"]
    loose = evaluate(gains, "tuned", manifest["model"], p["members"], p["seed"],
                     spread=Spread(**{**p["spread"], "min_headroom": -1.0}))
    every = {k: loose[k] for k in ("beats_defaults_fraction", "set", "defaults", "redrawn", "spread")}
    named = load_named(manifest["model"])
    # the headroom rule's inputs: the model's own, and the real drone's on each shared flight
    # (its mean motor command against the compensated ceiling at its mean battery voltage, the
    # means from the identified model's table of the real logs), under either firmware curve
    table = load_named("nanobench-cf21-id").info.get("flights", {})

    def ceiling(vbat: float, curve: str) -> float:
        return float(compensate(np.full((1, 4), PWM_MAX), np.array([vbat]), curve).max())

    headroom = {"model": hover_headroom(named.model, named.effects, Spread().headroom_at_s),
                "model_compensation_curve": named.effects.compensation_curve,
                "real_flights": {curve: {k: ceiling(f["mean_vbat"], curve) / f["mean_pwm"] - 1.0
                                         for k, f in table.items()} for curve in ("quadratic", "cubic")}}
    data = {"source": source, "model": manifest["model"], "randomize": manifest["randomize"],
            "seed": manifest["seed"], "timesteps": manifest["timesteps"], "wall_s": manifest["wall_s"],
            "gains_sha256": manifest["gains_sha256"], "checks": manifest["checks"], "population": p,
            "every_draw": every, "headroom": headroom}
    path = write_result(args.out, data, load)
    st, df = p["set"], p["defaults"]
    print(f"beats the defaults on {100 * p['beats_defaults_fraction']:.0f} % of {p['members']} drones "
          f"(median {1000 * st['median_rmse_3d_m']:.1f} mm vs {1000 * df['median_rmse_3d_m']:.1f} mm; "
          f"unstable {100 * st['unstable_fraction']:.0f} % / {100 * df['unstable_fraction']:.0f} %)")
    es, ed = every["set"], every["defaults"]
    print(f"with every draw kept (no headroom rule): beats the defaults on "
          f"{100 * every['beats_defaults_fraction']:.0f} %, unstable "
          f"{100 * es['unstable_fraction']:.0f} % / {100 * ed['unstable_fraction']:.0f} %")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
