"""What the simulated drone's estimator costs per second of flight, Kalman against noise model.

One :class:`cfrl.firmware.kalman_estimator.FirmwareEstimator` per deck and implementation,
ticked 1000 times (one simulated second) over a hovering truth with the firmware's own
parameter defaults; the best of ``--repeats`` runs (the host is shared: the minimum is the
cost, the rest is other load).  The twin runs at 1 kHz in real time, so the figure is also the
fraction of one core the estimator takes.  Writes ``bench/results/kalman_cost.json``.

Run: .venv/bin/python bench/kalman_cost.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from results_io import write_result

from cfrl.firmware.catalog import param_specs
from cfrl.firmware.kalman_estimator import FirmwareEstimator


def one_second(deck: str, implementation: str, flying: bool) -> float:
    """CPU seconds for 1000 ticks (one simulated second, after one second of warm-up)."""
    defaults = {f"{s.entry.group}.{s.entry.name}": s.default for s in param_specs()}
    est = FirmwareEstimator(deck, 0, 0.015, implementation, lambda n: defaults[n],
                            lambda: flying)
    est.select(2)

    def run(t0: int) -> None:
        for k in range(t0, t0 + 1000):
            t = k / 1000.0
            x = 0.1 * math.sin(t)
            est.update(t, 0.001, [x, 0.0, 1.0], [0.1 * math.cos(t), 0.0, 0.0],
                       [-0.1 * math.sin(t), 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])

    run(0)
    start = time.process_time()
    run(1000)
    return time.process_time() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    out: dict[str, dict[str, float]] = {}
    for deck in ("lighthouse", "flow"):
        for impl in ("kalman", "noise"):
            best = min(one_second(deck, impl, True) for _ in range(args.repeats))
            out.setdefault(deck, {})[f"{impl}_ms_per_s"] = round(best * 1000.0, 2)
        out[deck]["kalman_extra_ms_per_s"] = round(out[deck]["kalman_ms_per_s"]
                                                   - out[deck]["noise_ms_per_s"], 2)
        print(deck, out[deck])
    write_result("kalman_cost", {"repeats": args.repeats, "per_second_of_flight": out})
    return 0


if __name__ == "__main__":
    sys.exit(main())
