"""The same low-level policy streamed from the host and flown onboard, over a clean and a lossy
link: ``bench/results/onboard_link.json``.

For each version (v5 rates, v6 pure-rl) and each link (``sim://`` clean, and
``sim://?latency_ms=20&loss=0.1``: 20 ms each way, a tenth of the streamed packets lost each
way, :mod:`cfrl.link.faults`), one ``cfrl hover`` flight streamed (the host runs the policy at
100 Hz and sends its commands) and one ``cfrl hover --onboard`` (the twin runs the exported
app's C as its out-of-tree controller; the host sends nothing between take-off and landing).
Per flight: the final distance the verdict uses (the estimate's mean over the last 0.5 s of
the policy's time), the simulator's true final distance, and the mean distance over the
policy's time (every state the loop read).  The two modes start differently (streamed: from
rest on the floor; onboard: from the high-level take-off to 0.3 m), so a mode's mean distance
is compared across links, not with the other mode's.

Real time on the host's CPU: run it on a quiet host, once.

    nice -n 5 python bench/onboard_link.py
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from results_io import write_result  # noqa: E402

REPO_POLICIES = HERE.parent / "policies"
VERSIONS = ("v5", "v6")
LINKS = {"clean": "", "lossy": "latency_ms=20&loss=0.1"}
DURATION_S = 10.0


def fly(version: str, query: str, onboard: bool, app: Path) -> dict[str, Any]:
    from cfrl.services.hover_flight import hover

    parts = [p for p in (query, f"app={app}" if onboard else "") if p]
    uri = "sim://" + ("?" + "&".join(parts) if parts else "")
    t0 = time.monotonic()
    try:
        r = hover(policy=version, uri=uri, duration=DURATION_S, onboard=onboard)
    except Exception as exc:  # noqa: BLE001 - a flight that fails is a result too
        return {"uri": uri, "error": f"{type(exc).__name__}: {exc}", "wall_s": time.monotonic() - t0}
    s, f = r.summary, r.flight
    goal = np.asarray(s["target"], dtype=float)
    dist = np.linalg.norm(np.asarray(f.states)[:, :3] - goal, axis=1)
    out = {"uri": uri, "final_distance_m": s["final_distance_m"],
           "truth_final_distance_m": s.get("truth_final_distance_m"),
           "mean_distance_m": float(dist.mean()), "states": int(len(dist)),
           "late_ticks": s["late_ticks"], "wall_s": time.monotonic() - t0}
    if onboard:
        out["setpoints_streamed_onboard"] = s["setpoints_streamed_onboard"]
    else:
        out["actions"] = s["actions"]
        if s.get("motor_writes_skipped") is not None:
            out["motor_writes_skipped"] = s["motor_writes_skipped"]
    return out


def main() -> None:
    from cfrl.onboard.export import export_onboard

    os.environ.setdefault("CFRL_POLICIES", str(REPO_POLICIES))
    load = os.getloadavg()
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="cfrl-onboard-link-") as tmp:
        os.environ.setdefault("CFRL_SIM_EEPROM", str(Path(tmp) / "eeprom.json"))
        for v in VERSIONS:
            app = Path(tmp) / v
            export_onboard(v, app, root=REPO_POLICIES)
            results[v] = {}
            for mode, onboard in (("streamed", False), ("onboard", True)):
                for link, query in LINKS.items():
                    r = fly(v, query, onboard, app)
                    results[v][f"{mode}_{link}"] = r
                    keys = ("final_distance_m", "mean_distance_m", "error")
                    print(v, mode, link, {k: r.get(k) for k in keys}, flush=True)
            o = results[v]
            if "error" not in o["onboard_clean"] and "error" not in o["onboard_lossy"]:
                o["onboard_lossy_minus_clean_final_m"] = (o["onboard_lossy"]["final_distance_m"]
                                                          - o["onboard_clean"]["final_distance_m"])
    write_result("onboard_link", {"duration_s": DURATION_S, "links": LINKS, **results}, load_before=load)


if __name__ == "__main__":
    main()
