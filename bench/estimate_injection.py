"""How much of the sim-to-real path gap is the real drone's own state-estimate error?

The real drone's controller held its *estimate* on the setpoints, and the estimate is off the
Vicon truth (``bench/estimator_error.py``: a 0–40 ms lag and an 11–28 mm RMS wandering offset in
x/y).  A replay whose controller reads the simulated truth cannot reproduce that part of the
real path.  This flies each of the five shared flights on the fast path with a model several
ways — as ``cfrl sim replay --fast`` does (``none``); with the flight's own ``estimate − truth``
added to the position (``position``), the velocity (``velocity``) or both (``both``) the
simulated controller sees; with only the attitude error (``attitude``, the estimate's attitude
rotated back by its mount offset, :mod:`cfrl.realdata.estimate_error`); with all three
(``all``, what ``--estimate-error`` flies); with all three but the mount offset left in
(``all_mount_kept``: is removing it right?); and with only the position's wandering offset
(the lag aligned away per axis with the shift ``estimator_error.json`` found) — and records
each one's 3D path RMS difference and per-axis tracking-error ratios over the manoeuvre
window, and each flight's mount offset (degrees).
Writes ``bench/results/estimate_injection.json`` and the bar chart ``estimate_injection.png``
(path difference per flight and variant, the ``0.05 m`` median bar drawn in).

Run: .venv/bin/python bench/estimate_injection.py [--model nanobench-cf21-fwcal]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import RESULTS, write_result  # noqa: E402

from cfrl.geometry import quat_conj, quat_mul  # noqa: E402
from cfrl.realdata import SHORT_NAMES, judged_window, load_flight, shared_flight  # noqa: E402
from cfrl.realdata.estimate_error import logged_estimate_error  # noqa: E402
from cfrl.services.realdata import _controller  # noqa: E402
from cfrl.services.realdata_gap import sim_to_real_gap  # noqa: E402
from cfrl.sim.models import load_named  # noqa: E402
from cfrl.sim.replay import replay_flight, replay_setpoints, sim_origin  # noqa: E402

ORDER = ("circle", "helix", "circle_fast", "helix_fast", "trefoil")
VARIANTS = ("none", "position", "velocity", "both", "attitude", "all", "all_mount_kept",
            "position_offset_only")


def _errors(flight, lags: dict[str, dict[str, float]]) -> dict[str, tuple]:
    """(position, velocity, attitude) errors per variant (see the module's text)."""
    e = logged_estimate_error(flight)
    # the raw estimate against the truth: the mount offset not taken out
    kept = quat_mul(flight.estimate.quat, quat_conj(flight.truth.quat))
    kept /= np.linalg.norm(kept, axis=1, keepdims=True)
    dt = float(np.median(np.diff(flight.t)))
    offset = np.zeros_like(e.pos)
    for i, a in enumerate("xyz"):
        sh = int(round(lags[a]["lag_s"] / dt))
        offset[:, i] = flight.estimate.pos[:, i] - np.roll(flight.truth.pos[:, i], sh)
    return {"none": (None, None, None), "position": (e.pos, None, None), "velocity": (None, e.vel, None),
            "both": (e.pos, e.vel, None), "attitude": (None, None, e.att), "all": (e.pos, e.vel, e.att),
            "all_mount_kept": (e.pos, e.vel, kept),
            "position_offset_only": (np.nan_to_num(offset), None, None)}


def _plot(runs: dict[str, dict[str, dict]], summary: dict[str, dict], model: str) -> str:
    """Grouped bars: each flight's 3D path difference per variant, the medians in the legend."""
    fig, ax = plt.subplots(figsize=(11, 4.5))
    width = 0.8 / len(VARIANTS)
    x = np.arange(len(ORDER))
    for i, how in enumerate(VARIANTS):
        ax.bar(x + (i - (len(VARIANTS) - 1) / 2) * width, [runs[f][how]["path_rms_3d_m"] for f in ORDER],
               width, label=f"{how} (median {summary[how]['median_path_rms_3d_m']:.3f} m)")
    ax.axhline(0.05, color="k", linestyle="--", linewidth=1, label="0.05 m (issue 19's median bar)")
    ax.set_xticks(x, ORDER)
    ax.set_ylabel("path RMS difference, sim − real [m]")
    ax.set_title(f"the real estimate's error flown by the simulated controller ({model}, fast path, "
                 "manoeuvre window)")
    ax.set_ylim(0.0, 1.45 * max(runs[f][h]["path_rms_3d_m"] for f in ORDER for h in VARIANTS))
    ax.legend(fontsize=7, ncol=3, loc="upper left")  # above the bars: the limit leaves it room
    fig.tight_layout()
    fig.savefig(RESULTS / "estimate_injection.png", dpi=80)
    plt.close(fig)
    return "estimate_injection.png"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="nanobench-cf21-fwcal")
    args = ap.parse_args()
    load = os.getloadavg()
    lags = json.loads((RESULTS / "estimator_error.json").read_text())["flights"]
    named = load_named(args.model)
    runs: dict[str, dict[str, dict]] = {}
    mounts: dict[str, list[float] | None] = {}
    for short in ORDER:
        path = shared_flight(SHORT_NAMES[short])
        flight = load_flight(path)
        ctrl = _controller(flight, None)
        org = sim_origin(flight, named.model)
        mask = judged_window(flight, "manoeuvre").mask
        runs[short] = {}
        mounts[short] = logged_estimate_error(flight).mount_deg()
        for how, (pe, ve, ae) in _errors(flight, lags[path.stem]).items():
            if how == "all":  # the product's path: cfrl sim replay --fast --estimate-error
                tr = replay_flight(flight, [named.model], ctrl, aero=named.aero, effects=[named.effects],
                                   estimate_error=True).single()
            else:
                tr = replay_setpoints(flight.setpoint, [named.model], org, flight.initial_yaw(), ctrl,
                                      aero=named.aero, effects=[named.effects], vbat=flight.vbat,
                                      pos_error=pe, vel_error=ve, att_error=ae).single()
            gap = sim_to_real_gap(flight.t, flight.truth.pos, tr.pos, flight.setpoint.pos, mask)
            ratio = {a: gap.sim.rmse_m[a] / gap.real.rmse_m[a] for a in "xyz"}
            runs[short][how] = {"path_rms_3d_m": gap.path_rms_3d_m, "ratio": ratio,
                                "worst_ratio_off": max(abs(r - 1.0) for r in ratio.values())}
        print(short, {h: round(r["path_rms_3d_m"], 4) for h, r in runs[short].items()}, flush=True)
    summary = {how: {"median_path_rms_3d_m": float(np.median([runs[f][how]["path_rms_3d_m"] for f in ORDER])),
                     "worst_ratio_off": float(max(runs[f][how]["worst_ratio_off"] for f in ORDER))}
               for how in VARIANTS}
    plot = _plot(runs, summary, args.model)
    out = write_result("estimate_injection", {"model": args.model, "path": "fast", "window": "manoeuvre",
                                              "runs": runs, "mount_offset_deg": mounts,
                                              "summary": summary, "plot": plot}, load)
    print(summary)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
