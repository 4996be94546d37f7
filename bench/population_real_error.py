"""A gain set and the firmware defaults across a population that flies *real* estimate errors.

The population of ``cfrl gains check`` (:mod:`cfrl.services.population`) draws each member's
state-estimate error as a synthetic position wander; the replays of the real flights show the
velocity and attitude errors matter as much (``bench/estimate_injection.py``).  Here the same
100 members around the model instead fly the real drone's own logged error
(:mod:`cfrl.realdata.estimate_error`: position, velocity and attitude, the mount offset
removed): member i takes shared flight i mod 5, from a seeded start inside that flight's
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

from cfrl.control.gains import FIRMWARE_DEFAULTS  # noqa: E402
from cfrl.realdata import SHORT_NAMES, judged_window, load_flight, shared_flight  # noqa: E402
from cfrl.realdata.estimate_error import logged_estimate_error  # noqa: E402
from cfrl.rl.common.registry import resolve_gains  # noqa: E402
from cfrl.services.population import _stats, evaluate, fly_helix  # noqa: E402
from cfrl.sim.models import load_named  # noqa: E402
from cfrl.sim.population import sample  # noqa: E402

ORDER = ("circle", "helix", "circle_fast", "helix_fast", "trefoil")


def _real_errors(n: int, seed: int):
    """``(steps, dt)`` → (position, velocity, attitude) errors (steps, 2n, ·) for the doubled
    population (the set's copy i and the defaults' copy n + i fly the same error), and where
    each member's error came from."""
    flights = []
    for short in ORDER:
        fl = load_flight(shared_flight(SHORT_NAMES[short]))
        idx = np.flatnonzero(judged_window(fl, "manoeuvre").mask)
        flights.append((short, fl.t, logged_estimate_error(fl), idx))
    origin: list[dict] = []

    def errors(steps: int, dt: float):
        rng = np.random.default_rng(seed)
        pe = np.zeros((steps, 2 * n, 3))
        ve = np.zeros_like(pe)
        ae = np.zeros((steps, 2 * n, 4))
        ae[..., 3] = 1.0
        span = steps * dt
        origin.clear()
        for i in range(1, n):
            short, t, e, idx = flights[i % len(flights)]
            # a start that keeps the whole test inside the manoeuvre where the window allows
            t0 = float(rng.uniform(t[idx[0]], max(t[idx[0]], t[idx[-1]] - span)))
            rows = np.clip(np.searchsorted(t, t0 + np.arange(steps) * dt, side="right") - 1, 0, len(t) - 1)
            for j in (i, n + i):
                pe[:, j], ve[:, j], ae[:, j] = e.pos[rows], e.vel[rows], e.att[rows]
            origin.append({"member": i, "flight": short, "start_s": t0 - float(t[0])})
        return pe, ve, ae

    return errors, origin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default="policies/gains/v3")
    ap.add_argument("--model", default="nanobench-cf21-fwcal")
    ap.add_argument("--members", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    load = os.getloadavg()
    gid, gains, _ = resolve_gains(args.gains)
    named = load_named(args.model)
    n = args.members
    pop = sample(named.model, named.effects, n, args.seed)
    errors, origin = _real_errors(n, args.seed)
    rmse, unstable = fly_helix(pop.twice(), [gains] * n + [FIRMWARE_DEFAULTS] * n, errors=errors)
    r_set, r_def, u_set, u_def = rmse[:n], rmse[n:], unstable[:n], unstable[n:]
    beats = (~u_set) & (u_def | (r_set < r_def))
    real = {"set": _stats(r_set, u_set), "defaults": _stats(r_def, u_def),
            "beats_defaults_fraction": float(np.mean(beats))}
    synthetic = evaluate(gains, gid, args.model, n, args.seed)
    out = write_result("population_real_error", {
        "gains": gid, "gains_sha256": gains.sha256(), "model": args.model, "members": n,
        "seed": args.seed, "real_error": real,
        "synthetic_wander": {k: synthetic[k] for k in ("set", "defaults", "beats_defaults_fraction")},
        "errors_from": origin}, load)
    print("real errors:", real)
    print("synthetic wander:", {k: synthetic[k] for k in ("set", "defaults", "beats_defaults_fraction")})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
