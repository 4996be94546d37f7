"""What the Kalman port buys: the estimate error of replays of the five shared real flights.

Each shared flight's setpoints fly through the simulated Crazyflie over cflib in real time
(``cfrl sim replay``, no ``--estimate-error``) on the calibrated CF2.1 model
(``--model``), once with the Kalman port (``estimator=kalman``: the motion-capture positions
as external positions at ``--rate`` Hz after ``--delay-ms``, as a lab's system sends them) and
once on the noise model; the figure is the 3D RMS of the estimate less the simulated truth
over the replay (``estimate_error_rms_m``).  The real drone's own figure on the same flight
is computed the same way from its log (``stateEstimate.*`` against the Vicon truth), over
its rows above 5 cm.  The host load is recorded: a replay that fell behind
the wall clock skips time, and its row says how much.  Writes
``bench/results/kalman_replay.json``.

Run: .venv/bin/python bench/kalman_replay.py [--model nanobench-cf21-fwcal] [--rate 100]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

from cfrl.realdata import load_flight, shared_flight  # noqa: E402
from cfrl.services.realdata import replay  # noqa: E402

ORDER = ("circle", "helix", "circle_fast", "helix_fast", "trefoil")


def real_error(path: Path) -> float:
    """The real drone's 3D estimate error RMS, m, over its rows above 5 cm."""
    f = load_flight(path)
    raw = f.raw
    est = np.column_stack([raw[f"stateEstimate.{a}"] for a in "xyz"])
    truth = f.truth.pos
    ok = np.isfinite(est).all(axis=1) & np.isfinite(truth).all(axis=1) & (truth[:, 2] > 0.05)
    return float(np.sqrt(np.mean(np.sum((est[ok] - truth[ok]) ** 2, axis=1))))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="nanobench-cf21-fwcal")
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--delay-ms", type=float, default=10.0)
    ap.add_argument("--flights", default=",".join(ORDER))
    args = ap.parse_args()
    load = os.getloadavg()
    rows = {}
    for n in args.flights.split(","):
        path = shared_flight(n)
        row = {"real_estimate_error_rms_m": real_error(path)}
        for est in ("kalman", "noise"):
            uri = f"sim://?deck=lighthouse&estimator={est}&lh_rate={args.rate:g}&lh_delay_ms={args.delay_ms:g}"
            s = replay(path, model=args.model, uri=uri).summary
            row[est] = {"estimate_error_rms_m": s["estimate_error_rms_m"],
                        "path_rms_3d_m": s["gap"].get("path_rms_3d_m"),
                        "late_max_ms": s["late_max_ms"], "uri": s["uri"]}
        rows[n] = row
        print(n, {k: (v["estimate_error_rms_m"] if isinstance(v, dict) else v) for k, v in row.items()},
              flush=True)
    write_result("kalman_replay", {"model": args.model, "rate_hz": args.rate,
                                   "delay_ms": args.delay_ms, "flights": rows}, load)
    return 0


if __name__ == "__main__":
    sys.exit(main())
