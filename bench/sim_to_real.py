"""The sim-to-real gap on the five shared real flights, after calibrating on four of them.

The five shared NanoBench flights (a real Crazyflie 2.1, Vicon truth): circle and helix slow
and fast (firmware PID) and a fast trefoil (Mellinger).  ``cfrl sim calibrate`` fits the
thrust map and the linear drag, with the identified battery and firmware-compensation
effects on (:mod:`cfrl.sim.effects`), on four flights at once and holds the fifth out; the
call is timed.  Then every flight's setpoints are flown with the calibrated model on the fast
path (the kernel) and, with ``--link``, through the simulated Crazyflie over cflib in real
time, and judged over the manoeuvre window: each axis's tracking-error ratio (sim RMSE /
real RMSE against the setpoints) and the 3D path RMS difference; the default ``cf2x`` model
on the fast path for comparison.  Each row also carries what the issue asked to measure
first, for the real drone and the simulated one over the same window: the mean z offset from
the setpoint and the z oscillation about it (the z error less its 1 s running mean), the lag
behind the setpoint in x–y, and the share of samples with a motor at the 65 535 cap.  Writes
``bench/results/sim_to_real.json``, the overlay ``sim_to_real.png`` and the residuals (sim −
real per axis against time) ``sim_to_real_residual.png``.

Run: .venv/bin/python bench/sim_to_real.py [--link] [--name nanobench-cf21] [--holdout helix_fast]
     [--estimate-error]  (the model's replays fly each flight's own logged estimate error)
     [--fit thrust_curve_k,drag_k --effects battery,compensation,thrust_curve]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import RESULTS, write_result  # noqa: E402

from cfrl.realdata import SHORT_NAMES, judged_window, load_flight, shared_flight  # noqa: E402
from cfrl.realdata.identify import tracking_lag  # noqa: E402
from cfrl.services.realdata import calibrate, replay  # noqa: E402

ORDER = ("circle", "helix", "circle_fast", "helix_fast", "trefoil")
RATIO_BAR = 0.20
PATH_BAR_M = 0.05
RANGES = {"thrust_map_scale": (0.8, 1.0), "drag_k": (0.0, 0.8), "thrust_curve_k": (0.5, 0.75)}
"""The search ranges of the fitted parameters (within cfrl.sim.calibrate's own)."""


def diagnostics(f, pos: np.ndarray, pwm: np.ndarray | None) -> dict:
    """z offset and oscillation, x–y lag and time at the cap of one flight (real or simulated)."""
    m = judged_window(f).mask
    ez = (pos - f.setpoint.pos)[m, 2]
    n = max(1, int(round(1.0 / float(np.median(np.diff(f.t))))))
    running = np.convolve(ez, np.ones(n) / n, mode="same")
    out = {"z_mean_error_m": float(ez.mean()), "z_oscillation_m": float(np.std(ez - running)),
           "lag_s": tracking_lag(f.t, pos, f.setpoint.pos, m)}
    if pwm is not None:
        out["saturated_fraction"] = float(np.mean(np.any(pwm[m] >= 65534.5, axis=1)))
    return out


def _row(s: dict, f=None, trace=None) -> dict:
    g = s["gap"]
    ratio = {a: g["sim_rmse_m"][a] / g["real_rmse_m"][a] for a in "xyz"}
    return {"path_rms_3d_m": g["path_rms_3d_m"], "path_rms_m": g["path_rms_m"], "ratio": ratio,
            "real_rmse_m": g["real_rmse_m"], "sim_rmse_m": g["sim_rmse_m"],
            "worst_ratio_off": max(abs(r - 1.0) for r in ratio.values()),
            "window_s": g["window_s"], "controller": s["controller"],
            **({"late_max_ms": s["late_max_ms"], "late_median_ms": s["late_median_ms"]}
               if s["path"] == "link" else {}),
            **({"diagnostics": {"real": diagnostics(f, f.truth.pos, f.motors),
                                "sim": diagnostics(f, trace.pos, trace.pwm if s["path"] == "fast" else None)}}
               if f is not None else {})}


def _verdict(rows: dict[str, dict]) -> dict:
    paths = [r["path_rms_3d_m"] for r in rows.values()]
    worst = max(r["worst_ratio_off"] for r in rows.values())
    return {"median_path_rms_3d_m": float(np.median(paths)), "worst_ratio_off": worst,
            "ratios_within_20pct": bool(worst <= RATIO_BAR),
            "median_path_within_5cm": bool(np.median(paths) <= PATH_BAR_M)}


def plot(flights, traces: dict[str, list], out: Path) -> None:
    fig, axes = plt.subplots(len(flights), 2, figsize=(13, 3.6 * len(flights)), squeeze=False)
    for row, f in enumerate(flights):
        m = judged_window(f).mask
        sp = f.setpoint.pos
        ax = axes[row, 0]
        ax.plot(sp[m, 0], sp[m, 1], "k--", lw=1, label="setpoint")
        ax.plot(f.truth.pos[m, 0], f.truth.pos[m, 1], lw=2, label="real (Vicon)")
        for label, tr in traces.items():
            ax.plot(tr[row].pos[m, 0], tr[row].pos[m, 1], lw=1, label=label)
        ax.set_aspect("equal")
        ax.set_title(f"{f.name}: x–y over the manoeuvre", fontsize=9)
        ax.legend(fontsize=7)
        ax = axes[row, 1]
        t = f.t[m]
        ax.plot(t, sp[m, 2], "k--", lw=1)
        ax.plot(t, f.truth.pos[m, 2], lw=2)
        for tr in traces.values():
            ax.plot(t, tr[row].pos[m, 2], lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("z [m]")
        for a in axes[row]:
            a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def plot_residual(flights, traces: dict[str, list], out: Path) -> None:
    """Sim − real per axis against time over the manoeuvre, one row per flight."""
    fig, axes = plt.subplots(len(flights), 3, figsize=(15, 2.8 * len(flights)), squeeze=False)
    for row, f in enumerate(flights):
        m = judged_window(f).mask
        t = f.t[m]
        for a, ax in enumerate(axes[row]):
            for label, tr in traces.items():
                ax.plot(t, (tr[row].pos - f.truth.pos)[m, a], lw=0.8, label=label)
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_title(f"{f.name}: sim − real, {'xyz'[a]}", fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[row, 0].set_ylabel("m")
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out, dpi=70)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", default="nanobench-cf21")
    ap.add_argument("--holdout", default="helix_fast", choices=ORDER)
    ap.add_argument("--link", action="store_true", help="also replay through the simulated Crazyflie")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--points", type=int, default=4)
    ap.add_argument("--no-calibrate", action="store_true", help="judge the existing model NAME")
    ap.add_argument("--fit", default="thrust_map_scale,drag_k", help="parameters to fit, comma-separated")
    ap.add_argument("--effects", default="battery,compensation", help="effects on, comma-separated")
    ap.add_argument("--out", default="sim_to_real", help="result name under bench/results/")
    ap.add_argument("--estimate-error", action="store_true",
                    help="the model's replays (both paths) fly each flight's own logged estimate error")
    ap.add_argument("--link-only", action="store_true",
                    help="only the link path, added to an existing result file --out")
    args = ap.parse_args()
    load = os.getloadavg()
    paths = {n: shared_flight(n) for n in ORDER}
    data: dict = {"flights": {n: SHORT_NAMES[n] for n in ORDER}, "model": args.name,
                  "estimate_error": args.estimate_error}
    ee = args.estimate_error
    if not args.no_calibrate:
        fit_on = [n for n in ORDER if n != args.holdout]
        t0, c0 = time.perf_counter(), time.process_time()
        fit = [p for p in args.fit.split(",") if p]
        rep = calibrate([paths[n] for n in fit_on], args.name, fit,
                        holdout=[paths[args.holdout]], rounds=args.rounds, points=args.points, force=True,
                        effects=[e for e in args.effects.split(",") if e],
                        ranges={p: RANGES[p] for p in fit if p in RANGES}, estimate_error=args.estimate_error)
        wall = time.perf_counter() - t0
        s = rep.summary
        data["calibration"] = {"wall_s": wall, "cpu_s": time.process_time() - c0, "fitted_on": fit_on,
                               "held_out": args.holdout, "params": fit,
                               "values": s["values"], "uncertainty": s["uncertainty"],
                               "evaluations": s["evaluations"], "warnings": s["warnings"],
                               "effects": s["effects"], "rounds": args.rounds, "points": args.points,
                               "held_out_path_rms_3d_m": {r["flight"]: r["after"]["path_rms_3d_m"]
                                                          for r in s["held_out"]}}
        print(f"calibrated {args.name} on {', '.join(fit_on)} in {wall:.0f} s: {s['values']} "
              f"(uncertainty {s['uncertainty']})", flush=True)
    flights = [load_flight(paths[n]) for n in ORDER]
    if args.link_only:
        from results_io import read_result

        old = read_result(args.out)
        link = {}
        for n in ORDER:
            link[n] = _row(replay(paths[n], model=args.name, estimate_error=ee).summary)
            print(n, round(link[n]["path_rms_3d_m"], 4), link[n]["ratio"], flush=True)
        old["meta_fast_paths"] = old.pop("meta")  # the fast-path run; "meta" is this link run
        old["replay"]["link"] = link
        old["verdict"]["link"] = _verdict(link)
        print(old["verdict"])
        print(f"wrote {write_result(args.out, old, load)}")
        return
    traces: dict[str, list] = {"sim cf2x": [], f"sim {args.name}": []}
    results: dict[str, dict] = {"fast_cf2x": {}, "fast": {}}
    if args.link:
        results["link"] = {}
        traces[f"sim {args.name} (link)"] = []
    for n in ORDER:
        for key, model, label in (("fast_cf2x", "cf2x", "sim cf2x"), ("fast", args.name, f"sim {args.name}")):
            r = replay(paths[n], model=model, fast=True, estimate_error=ee and key == "fast")
            results[key][n] = _row(r.summary, flights[ORDER.index(n)], r.traces["sim"])
            traces[label].append(r.traces["sim"])
        if args.link:
            r = replay(paths[n], model=args.name, estimate_error=ee)
            results["link"][n] = _row(r.summary, flights[ORDER.index(n)], r.traces["sim"])
            traces[f"sim {args.name} (link)"].append(r.traces["sim"])
        print(n, {k: (round(v[n]["path_rms_3d_m"], 4), {a: round(x, 2) for a, x in v[n]["ratio"].items()})
                  for k, v in results.items()}, flush=True)
    data["replay"] = results
    data["verdict"] = {k: _verdict(v) for k, v in results.items()}
    plot(flights, traces, RESULTS / f"{args.out}.png")
    plot_residual(flights, traces, RESULTS / f"{args.out}_residual.png")
    data["plot"] = f"{args.out}.png"
    data["residual_plot"] = f"{args.out}_residual.png"
    path = write_result(args.out, data, load)
    print(data["verdict"])
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
