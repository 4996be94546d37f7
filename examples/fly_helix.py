"""Fly the report's helix on the simulated Crazyflie (``sim://``) through the real cflib.

Shows :func:`cfrl.services.fly.fly_helix`, the job behind ``cfrl fly helix``: preflight,
take-off, the helix (radius 0.3 m, rise 0.5 m, 10 s), landing, on the drone's own gains (the
firmware defaults) with the Lighthouse deck, in real time (about 20 s).  Prints the per-axis
RMSE, in metres, of the drone's state estimate and of the simulator's ground truth against
the helix.  The MCAP log and the simulated drone's EEPROM go to a temporary folder.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from cfrl.services.fly import fly_helix


def main() -> dict[str, dict[str, float]]:
    """The helix's RMSE per axis, m: ``{"estimate": {x, y, z}, "truth": {x, y, z}}``."""
    with tempfile.TemporaryDirectory(prefix="cfrl-example-") as tmp:
        uri = f"sim://?deck=lighthouse&eeprom={Path(tmp) / 'eeprom.json'}"
        s = fly_helix(deck="lighthouse", uri=uri, log=Path(tmp) / "helix.mcap").summary
    rmse = {"estimate": s["rmse_m"], "truth": s["truth_rmse_m"]}
    for what, r in rmse.items():
        print(f"helix RMSE ({what}): " + ", ".join(f"{a} {1000 * r[a]:.1f} mm" for a in "xyz"))
    return rmse


if __name__ == "__main__":
    main()
