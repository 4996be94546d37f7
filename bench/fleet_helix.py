"""A served fleet's helices, streamed against uploaded, side by side on this host.

For each N (default 1, 2, 4, 8) it starts ``cfrl sim serve --drones N --port 0 --fleet-file F
--deck lighthouse`` as a subprocess, as a lab would (one process, every drone its own clock
thread), and flies ``cfrl fleet fly helix`` on that fleet file through cflib over UDP twice:
streamed (the default: setpoints at 50 Hz from one host thread per drone) and ``--uploaded``
(each drone's helix in its trajectory memory, flown by its own planner).  Per drone it keeps
the tracking RMSE per axis and its worst axis, the clock it was judged on, and, from the
server's stop summary, how late that drone's clock ran over the whole serving (``late_ms``
and the worst ``late_ms_max``).  N = 1 is the baseline: one drone keeps real time here.

With more drones than the cores can run in real time every drone's clock falls behind the
wall clock.  Streamed, the setpoints then reach it in bursts, and a served drone (which keeps
no journal) is judged on the host's clock mapped onto its own; uploaded, it flies on its own
clock and is judged from the start its controller's setpoints show.

Results go to ``bench/results/fleet_helix.json``.

    .venv/bin/python bench/fleet_helix.py [--drones 1 2 4 8] [--duration 10]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

SPACING_M = 0.6
"""The served drones' grid: a drone climbing to its helix's start (0.3 m along x) stays more
than the default 0.251 m minimum separation from its neighbour standing 0.6 m away."""
GEOFENCE_MAX_M = (2.0, 2.0, 2.0)
"""8 drones in 3 columns fly out to x = 1.5 m: the box's far corner moved from 1.5 m to 2 m."""


def serve(n: int, work: Path, tag: str) -> tuple[subprocess.Popen, Path]:
    fleet_file = work / f"crazyflies_{n}_{tag}.yaml"  # its own: the server writes it once it is up
    cmd = [sys.executable, "-m", "cfrl.cli.main", "sim", "serve", "--drones", str(n), "--port", "0",
           "--spacing", str(SPACING_M), "--deck", "lighthouse", "--eeprom", str(work / f"e{n}{tag}.json"),
           "--fleet-file", str(fleet_file), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not fleet_file.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"sim serve --drones {n} did not come up: {proc.communicate()[1][-500:]!r}")
        time.sleep(0.1)
    return proc, fleet_file


def one_fleet(n: int, uploaded: bool, duration: float, work: Path) -> dict[str, Any]:
    from dataclasses import replace

    from cfrl.config import FlightLimits
    from cfrl.services.fleet_flight import fleet_fly_helix

    proc, fleet_file = serve(n, work, "uploaded" if uploaded else "streamed")
    try:
        out = fleet_fly_helix(fleet_file, deck="lighthouse", duration=duration, uploaded=uploaded,
                              max_rmse=0.10, limits=replace(FlightLimits(), geofence_max=GEOFENCE_MAX_M))
    finally:
        proc.terminate()
        stdout, _ = proc.communicate(timeout=60)
    summary = json.loads(stdout)
    served = summary.get("drones") or [dict(summary, name="cf1")]
    late = {d["name"]: d["realtime"] for d in served}
    rows = []
    for r in out["drones"]:
        rt = late.get(r["name"], {})
        rows.append({"name": r["name"], "ok": r["ok"], "clock": r.get("clock"), "rmse_m": r.get("rmse_m"),
                     "rmse_max_m": max(r["rmse_m"].values()) if r.get("rmse_m") else None,
                     "error": r.get("error"), "late_ms": rt.get("late_ms"),
                     "late_ms_max": rt.get("late_ms_max"), "skipped_ms": rt.get("skipped_ms"),
                     "start": (r.get("uploaded") or {}).get("start")})
    worst = [r["rmse_max_m"] for r in rows if r["rmse_max_m"] is not None]
    row = {"drones": n, "uploaded": uploaded, "served_s": summary.get("served_s"),
           "start_skew_s": out.get("start_skew_s"), "failure": out.get("failure"), "rows": rows,
           "worst_rmse_m": max(worst) if worst else None,
           "worst_late_ms_max": max((r["late_ms_max"] or 0) for r in rows)}
    print(json.dumps({k: row[k] for k in ("drones", "uploaded", "worst_rmse_m", "worst_late_ms_max",
                                          "failure")}), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--drones", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--duration", type=float, default=10.0)
    a = ap.parse_args()
    load = os.getloadavg()
    import cflib.crtp

    cflib.crtp.init_drivers()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "no-config.toml").write_text("")
        os.environ["CFRL_CONFIG"] = str(work / "no-config.toml")
        os.environ.pop("CFRL_URI", None)
        fleets = [one_fleet(n, up, a.duration, work) for n in a.drones for up in (False, True)]

    def worst(n: int, up: bool) -> float | None:
        return next(f["worst_rmse_m"] for f in fleets if f["drones"] == n and f["uploaded"] == up)

    out = {"duration_s": a.duration, "spacing_m": SPACING_M, "geofence_max_m": list(GEOFENCE_MAX_M),
           "fleets": fleets,
           "worst_rmse_m": {"streamed": {str(n): worst(n, False) for n in a.drones},
                            "uploaded": {str(n): worst(n, True) for n in a.drones}},
           "worst_late_ms_max": {str(n): max(f["worst_late_ms_max"] for f in fleets if f["drones"] == n)
                                 for n in a.drones}}
    print(write_result("fleet_helix", out, load))


if __name__ == "__main__":
    main()
