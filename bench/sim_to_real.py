"""The sim-to-real gap on the shared real flights, before and after calibration.

For each shared NanoBench flight (a real Crazyflie 2.1, firmware PID, Vicon truth) the
recorded setpoints are flown in simulation with the same controller (fast numpy path), first
with the default ``cf2x`` model, then with a model calibrated on the ``--fit-on`` flight(s)
(the others are held out).  Printed: per flight, the real and simulated tracking RMSE against
the setpoints per axis, and the RMS difference between the two paths per axis and in 3D, as
a Markdown table; also how far the onboard streams in each file lag the Vicon clock.  Writes
an overlay plot (real, sim before, sim after, setpoints) and the calibrated model.

Run: .venv/bin/python bench/sim_to_real.py [--fit-on circle|helix|both] [--name nanobench-cf21]
     [--plot flight_logs/sim_to_real.png] [--rounds 4] [--points 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cfrl.realdata import RealFlight, shared_flight  # noqa: E402
from cfrl.services.realdata import calibrate  # noqa: E402

FLIGHTS = ("circle", "helix")


def onboard_lag_s(f: RealFlight, max_shift: int = 10) -> float:
    """How late the onboard estimate runs behind the Vicon in the file, s: the shift of the
    estimate that best matches the Vicon x-y path over the flight (whole samples)."""
    if f.estimate is None:
        return float("nan")
    a, b = f.setpoint.window
    a, b = a + max_shift, b - max_shift
    est, vicon = f.estimate.pos[:, :2], f.truth.pos[a:b, :2]
    best = min(range(-max_shift, max_shift + 1),
               key=lambda k: np.mean(np.sum((est[a + k:b + k] - vicon) ** 2, axis=1)))
    return best * float(np.median(np.diff(f.t)))


def _xyz(d: dict) -> str:
    return " / ".join(f"{d[a]:.3f}" for a in "xyz")


def table(summary: dict) -> str:
    rows = [("fitted", r) for r in summary["fitted"]] + [("held out", r) for r in summary["held_out"]]
    out = ["| flight | role | model | real RMSE x / y / z [m] | sim RMSE x / y / z [m] "
           "| path RMS diff x / y / z [m] | path RMS diff 3D [m] |",
           "|---|---|---|---|---|---|---|"]
    for role, r in rows:
        for when, label in (("before", "cf2x (default)"), ("after", summary["name"])):
            g = r[when]
            out.append(f"| {r['flight']} | {role} | {label} | {_xyz(g['real_rmse_m'])} "
                       f"| {_xyz(g['sim_rmse_m'])} | {_xyz(g['path_rms_m'])} | {g['path_rms_3d_m']:.3f} |")
    return "\n".join(out)


def plot(flights: list[RealFlight], before: list, after: list, name: str, out: Path) -> Path:
    fig, axes = plt.subplots(len(flights), 3, figsize=(16, 4.5 * len(flights)), squeeze=False)
    for row, (f, b, a) in enumerate(zip(flights, before, after, strict=True)):
        first, last = f.setpoint.window
        k = slice(first, last)
        t = f.t[k]
        sp = f.setpoint.pos[k]
        ax = axes[row, 0]
        ax.plot(sp[:, 0], sp[:, 1], "k--", lw=1, label="setpoint")
        ax.plot(f.truth.pos[k, 0], f.truth.pos[k, 1], lw=2, label="real (Vicon)")
        ax.plot(b.pos[k, 0], b.pos[k, 1], lw=1, label="sim cf2x")
        ax.plot(a.pos[k, 0], a.pos[k, 1], lw=1, label=f"sim {name}")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{f.name}: x-y")
        ax.legend(fontsize=8)
        for col, axis in ((1, 0), (2, 2)):
            ax = axes[row, col]
            ax.plot(t, sp[:, axis], "k--", lw=1, label="setpoint")
            ax.plot(t, f.truth.pos[k, axis], lw=2, label="real (Vicon)")
            ax.plot(t, b.pos[k, axis], lw=1, label="sim cf2x")
            ax.plot(t, a.pos[k, axis], lw=1, label=f"sim {name}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"{'xyz'[axis]} [m]")
            ax.set_title(f"{f.name}: {'xyz'[axis]}(t)")
        for ax in axes[row]:
            ax.grid(True, alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit-on", choices=(*FLIGHTS, "both"), default="circle")
    ap.add_argument("--name", default="nanobench-cf21")
    ap.add_argument("--plot", type=Path, default=Path("flight_logs/sim_to_real.png"))
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--points", type=int, default=5)
    args = ap.parse_args()
    fit_names = FLIGHTS if args.fit_on == "both" else (args.fit_on,)
    held_names = [n for n in FLIGHTS if n not in fit_names]
    t0 = time.perf_counter()
    rep = calibrate([shared_flight(n) for n in fit_names], args.name,
                    holdout=[shared_flight(n) for n in held_names], rounds=args.rounds, points=args.points)
    s = rep.summary
    fitted = ", ".join(f"{k} = {v:.4g}" for k, v in s["values"].items())
    print(f"calibrated {args.name} on {', '.join(fit_names)} ({s['evaluations']} candidates, "
          f"{time.perf_counter() - t0:.0f} s): {fitted}")
    print(f"model written to {s['model_path']}\n")
    print(table(s))
    print()
    for f in rep.flights:
        lag_ms = onboard_lag_s(f) * 1000
        print(f"{f.name}: onboard streams lag the Vicon by about {lag_ms:.0f} ms in the file")
    out = plot(rep.flights, rep.traces["before"], rep.traces["after"], args.name, args.plot)
    print(f"\noverlay plot: {out}")


if __name__ == "__main__":
    main()
