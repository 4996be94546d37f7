"""The real Crazyflie's state-estimate error on the five shared flights (for the population).

Each NanoBench log holds the drone's own estimate (``est_stateEstimate_x/y/z``) beside the
motion-capture truth (``px``/``py``/``pz``).  Over the flight less its first and last 3 s
in the air (take-off and landing), per axis: the estimate's lag behind the truth (the shift,
in 10 ms samples within ±150 ms, that minimises the RMS difference), the RMS of the remaining
offset about its mean, and its correlation time (−dt / ln ρ₁ from the lag-one
autocorrelation, the first-order Gauss–Markov fit :mod:`cfrl.sim.estimator` simulates).
Over the same rows, the velocity estimate's error (``est_stateEstimate_v*`` less the Vicon
velocity) and the attitude estimate's (roll, pitch, yaw of the rotation from the Vicon
attitude to the estimate's, its mount offset removed: what ``cfrl sim replay --estimate-error``
flies, :mod:`cfrl.realdata.estimate_error`): RMS about the mean, the mean, and the correlation
time, per axis (``velocity`` m/s, ``attitude`` rad; no lag search).
Writes ``bench/results/estimator_error.json``.

Run: .venv/bin/python bench/estimator_error.py
"""

from __future__ import annotations

import csv
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

from cfrl.geometry import rpy_from_quat  # noqa: E402
from cfrl.realdata import load_flight  # noqa: E402
from cfrl.realdata.estimate_error import logged_estimate_error  # noqa: E402
from cfrl.realdata.paths import SHARED_FLIGHTS, real_flights_dir  # noqa: E402

TRIM_S = 3.0
MAX_SHIFT = 15


def _columns(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(f))
    data = np.array([[float(x) if x != "" else np.nan for x in r] for r in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def _axis(truth: np.ndarray, est: np.ndarray, i0: int, i1: int, dt: float) -> dict[str, float]:
    best = None
    for sh in range(-MAX_SHIFT, MAX_SHIFT + 1):
        e = est[i0:i1] - truth[i0 - sh:i1 - sh]
        e = e[np.isfinite(e)]
        rms = float(np.std(e))
        if best is None or rms < best[1]:
            best = (sh, rms, e)
    sh, rms, e = best
    e = e - e.mean()
    rho = float(np.corrcoef(e[:-1], e[1:])[0, 1])
    tau = -dt / np.log(rho) if 0.0 < rho < 1.0 else float("inf")
    return {"lag_s": sh * dt, "sd_m": rms, "tau_s": float(tau), "rho1": rho}


def _wander(e: np.ndarray, dt: float) -> dict[str, float]:
    """RMS about the mean, the mean and the lag-one correlation time of one error series."""
    e = e[np.isfinite(e)]
    d = e - e.mean()
    rho = float(np.corrcoef(d[:-1], d[1:])[0, 1])
    tau = -dt / np.log(rho) if 0.0 < rho < 1.0 else float("inf")
    return {"sd": float(np.std(d)), "mean": float(e.mean()), "tau_s": float(tau)}


def _rates_and_attitude(path: Path, i0: int, i1: int, dt: float) -> dict[str, dict[str, dict[str, float]]]:
    err = logged_estimate_error(load_flight(path))
    rpy = rpy_from_quat(err.att[i0:i1])
    return {"velocity": {a: _wander(err.vel[i0:i1, i], dt) for i, a in enumerate("xyz")},
            "attitude": {a: _wander(rpy[:, i], dt) for i, a in enumerate(("roll", "pitch", "yaw"))},
            "mount_offset_deg": err.mount_deg()}


def main() -> None:
    load = os.getloadavg()
    flights: dict[str, dict[str, dict[str, float]]] = {}
    other: dict[str, dict] = {}
    for name in SHARED_FLIGHTS:
        c = _columns(real_flights_dir() / name)
        dt = float(np.nanmedian(np.diff(c["t"])))
        air = np.flatnonzero(c["pz"] > 0.2)
        trim = int(round(TRIM_S / dt))
        i0, i1 = air[0] + trim, air[-1] - trim
        flights[Path(name).stem] = {ax: _axis(c[f"p{ax}"], c[f"est_stateEstimate_{ax}"], i0, i1, dt)
                                    for ax in "xyz"}
        other[Path(name).stem] = _rates_and_attitude(real_flights_dir() / name, i0, i1, dt)
    pid = [f for f in flights if "trefoil" not in f]

    def span(axes: str, key: str, among: list[str]) -> list[float]:
        v = [flights[f][a][key] for f in among for a in axes]
        return [float(min(v)), float(max(v))]

    mel = [f for f in flights if "trefoil" in f]
    summary = {"xy_sd_m": span("xy", "sd_m", list(flights)), "xy_tau_s": span("xy", "tau_s", list(flights)),
               "z_sd_m_pid": span("z", "sd_m", pid), "z_sd_m_mellinger": span("z", "sd_m", mel),
               "z_tau_s": span("z", "tau_s", list(flights)), "lag_s": span("xyz", "lag_s", list(flights)),
               "median_xy_tau_s": float(np.median([flights[f][a]["tau_s"] for f in flights for a in "xy"]))}

    def span2(part: str, axes: tuple[str, ...], key: str) -> list[float]:
        v = [other[f][part][a][key] for f in other for a in axes]
        return [float(min(v)), float(max(v))]

    summary.update({"vel_xy_sd_mps": span2("velocity", ("x", "y"), "sd"),
                    "vel_z_sd_mps": span2("velocity", ("z",), "sd"),
                    "vel_xy_tau_s": span2("velocity", ("x", "y"), "tau_s"),
                    "tilt_sd_rad": span2("attitude", ("roll", "pitch"), "sd"),
                    "tilt_mean_rad": span2("attitude", ("roll", "pitch"), "mean"),
                    "tilt_tau_s": span2("attitude", ("roll", "pitch"), "tau_s"),
                    "yaw_sd_rad": span2("attitude", ("yaw",), "sd")})
    path = write_result("estimator_error", {"trim_s": TRIM_S, "flights": flights, "estimate": other,
                                            "summary": summary}, load)
    for f, axes in flights.items():
        print(f, "  ".join(f"{a}: lag {1000 * v['lag_s']:+.0f} ms sd {1000 * v['sd_m']:.1f} mm "
                           f"tau {v['tau_s']:.2f} s" for a, v in axes.items()))
    print(summary)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
