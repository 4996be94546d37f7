"""A gain set and the firmware defaults across a population that flies *real* estimate errors.

The population of ``cfrl gains check`` (:mod:`cfrl.services.population`) draws each member's
state-estimate error as a synthetic position wander; the replays of the real flights show the
velocity and attitude errors matter as much (``bench/estimate_injection.py``).  Here the same
100 members around the model instead fly the real drone's own logged error
(:mod:`cfrl.realdata.estimate_error`: position, velocity and attitude, the mount offset
removed; :mod:`cfrl.services.population_real`, what ``cfrl gains check --real-errors``
flies): member i takes shared flight i mod 5, from a seeded start inside that flight's
manoeuvre window, for the whole helix test; both sets fly each member with the same error;
member 0, the nominal model, flies none (as the population's own rule).  Records, per set, the
median, worst 10 % and unstable fraction of the 3D helix RMSE and the share of drones on which
the set beats the defaults, beside the same set's figures with the synthetic wander.
Writes ``bench/results/population_real_error.json``.

Run: .venv/bin/python bench/population_real_error.py [--gains policies/gains/v3]
     [--model nanobench-cf21-fwcal] [--members 100] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

from cfrl.rl.common.registry import resolve_gains  # noqa: E402
from cfrl.services.population import evaluate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default="policies/gains/v3")
    ap.add_argument("--model", default="nanobench-cf21-fwcal")
    ap.add_argument("--members", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    load = os.getloadavg()
    gid, gains, _ = resolve_gains(args.gains)
    n = args.members
    res = evaluate(gains, gid, args.model, n, args.seed, real_errors=True)
    real = {k: res[k] for k in ("set", "defaults", "beats_defaults_fraction")}
    synthetic = evaluate(gains, gid, args.model, n, args.seed)
    out = write_result("population_real_error", {
        "gains": gid, "gains_sha256": gains.sha256(), "model": args.model, "members": n,
        "seed": args.seed, "real_error": real,
        "synthetic_wander": {k: synthetic[k] for k in ("set", "defaults", "beats_defaults_fraction")},
        "errors_from": res["errors_from"]}, load)
    print("real errors:", real)
    print("synthetic wander:", {k: synthetic[k] for k in ("set", "defaults", "beats_defaults_fraction")})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
