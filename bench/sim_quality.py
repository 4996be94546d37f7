"""Simulation quality: the firmware gains on the report's 10 s helix, both physics backends.

Measures what the "Simulation quality" paragraph of docs/benchmarks.md quotes: per-axis RMSE of the
Mellinger (firmware defaults) on both backends, the RMS distance between the two backends'
paths (plain, and with ground effect and drag on), and the firmware PID on the same helix.
Writes ``bench/results/sim_quality.json`` via ``results_io``.

Usage: .venv/bin/python bench/sim_quality.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from cfrl.analysis.metrics import tracking
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.trajectories import Helix
from cfrl.sim.aero import AeroOptions
from cfrl.sim.closed_loop import fly

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

BACKENDS = ("numpy", "pybullet")


def _rms_distance(a: np.ndarray, b: np.ndarray) -> float:
    """RMS over time of the 3D distance between two (T, 3) paths, m."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def main() -> int:
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    helix = Helix()
    out: dict = {"trajectory": {"name": "helix", "radius_m": helix.radius, "height_m": helix.height,
                                "duration_s": helix.duration, "speed_m_s": helix.speed}}
    mel = {b: fly(helix, gains=FIRMWARE_DEFAULTS, backend=b) for b in BACKENDS}
    out["mellinger_firmware"] = {b: tracking(tr.pos, tr.ref).to_dict() for b, tr in mel.items()}
    out["backend_rms_diff_m"] = _rms_distance(mel["numpy"].pos, mel["pybullet"].pos)
    aero = AeroOptions(ground_effect=True, drag=True)
    low = Helix(z0=0.1, duration=4.0)  # near the floor, where the ground effect acts
    ga = {b: fly(low, gains=FIRMWARE_DEFAULTS, backend=b, aero=aero) for b in BACKENDS}
    out["backend_rms_diff_aero_m"] = _rms_distance(ga["numpy"].pos, ga["pybullet"].pos)
    pid = {b: fly(helix, controller="pid", backend=b) for b in BACKENDS}
    out["pid_firmware"] = {b: tracking(tr.pos, tr.ref).to_dict() for b, tr in pid.items()}
    out["wall_s"] = time.perf_counter() - t0
    for name in ("mellinger_firmware", "pid_firmware"):
        for b in BACKENDS:
            r = out[name][b]["rmse_m"]
            print(f"{name:<20} {b:<9} RMSE x {1e3 * r['x']:.2f}  y {1e3 * r['y']:.2f}  "
                  f"z {1e3 * r['z']:.2f} mm")
    print(f"backends agree to {out['backend_rms_diff_m']:.2e} m RMS "
          f"({out['backend_rms_diff_aero_m']:.2e} m with ground effect and drag)")
    print(f"wrote {write_result('sim_quality', out, load_before)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
