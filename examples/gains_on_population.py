"""Judge a gain set across a small population of simulated drones around a calibrated model.

Shows :func:`cfrl.services.population.check_gains`, the job behind ``cfrl gains check``: the
shipped gain set ``v3`` and the firmware defaults fly the report's helix (radius 0.3 m, rise
0.5 m, 10 s after a 3 s hover) on the same 5 drones drawn around ``nanobench-cf21-fwcal``
(member 0 is the model itself), in the fast simulation (a few seconds).  Prints each set's
median 3D helix RMSE (m), its RMSE on the model itself (m), the fraction of drones that went
unstable, and the fraction of drones on which ``v3`` beats the defaults.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cfrl.services.population import check_gains

V3 = Path(__file__).resolve().parents[1] / "policies" / "gains" / "v3"


def main(members: int = 5) -> dict[str, Any]:
    """The population summary (as ``cfrl gains check --json`` prints it)."""
    r = check_gains(str(V3), "nanobench-cf21-fwcal", n=members, seed=0)
    for name, key in (("v3", "set"), ("firmware defaults", "defaults")):
        print(f"{name}: median RMSE {r[key]['median_rmse_3d_m']:.4f} m, on the model itself "
              f"{r['nominal'][key + '_rmse_3d_m']:.4f} m, unstable {r[key]['unstable_fraction']:.0%}")
    print(f"v3 beats the defaults on {r['beats_defaults_fraction']:.0%} of {r['members']} drones")
    return r


if __name__ == "__main__":
    main()
