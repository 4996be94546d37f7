"""Replay a real Crazyflie 2.1 flight in the fast simulation and measure the sim-to-real gap.

Shows :func:`cfrl.services.realdata.replay`, the job behind ``cfrl sim replay --fast
--estimate-error``: the shared NanoBench slow circle (``$CFRL_REAL_FLIGHTS``, see
:func:`cfrl.realdata.shared_flight`) has its setpoints flown on the closed-loop kernel by the
calibrated model ``nanobench-cf21-fwcal``, whose controller also sees the flight's own logged
estimate error.  Prints, over the manoeuvre, the RMS distance between the simulated and the real
path (m) and, per axis, the simulated tracking RMSE over the real one (a ratio; 1 is a match).
"""

from __future__ import annotations

from typing import Any

from cfrl.realdata import shared_flight
from cfrl.services.realdata import replay


def main() -> dict[str, Any]:
    """The replay's gap (``path_rms_3d_m`` m, ``sim_rmse_m`` and ``real_rmse_m`` per axis m)."""
    gap = replay(shared_flight("circle"), model="nanobench-cf21-fwcal", fast=True,
                 estimate_error=True).summary["gap"]
    print(f"path difference, sim against real: {gap['path_rms_3d_m']:.4f} m RMS")
    print("tracking RMSE, sim / real: " + ", ".join(
        f"{a} {gap['sim_rmse_m'][a] / gap['real_rmse_m'][a]:.3f}" for a in "xyz"))
    return gap


if __name__ == "__main__":
    main()
