"""Which effect explains which part of the five real flights: identification and residuals.

From the data alone (no simulation), per shared flight (:mod:`cfrl.realdata.identify`):

- **firmware battery compensation**: the PID's logged thrust command pushed through the
  firmware's ``motorsCompensateBatteryVoltage`` and cap against the logged motor commands
  (RMS, PWM counts), and without it;
- **battery**: rotor thrust along body z against a thrust model in the logged PWM alone and
  one in the motor voltage P·V: residual RMS (m/s²) and the residual's correlation with the
  battery voltage; the loaded-battery fit (rest voltage, sag per unit load);
- **drag**: the horizontal acceleration not explained by the tilted thrust against −k·v;
- **motor trim** (each motor's mean command relative to the four) and **saturation** (time at
  the 65 535 cap);
- **thrust curve** (the 2025.12 firmware the flights ran): rotor thrust along body z against
  Bitcraze's thrust-stand cubic of the motor voltage, its scale k and R², beside the CF2X map in
  P·V (``sim_effects_thrust_curve.png``: the residual against the motor voltage), and that
  firmware's cubic compensation against the logged motors.

With ``--ablation`` it also replays each flight (fast path) with the calibrated model, all
its effects on and each switched off in turn, so the path RMS difference shows what each term
buys.  Writes ``bench/results/sim_effects.json`` and the residual plots
``sim_effects_battery.png``, ``sim_effects_compensation.png``, ``sim_effects_drag.png``.

Run: .venv/bin/python bench/sim_effects.py [--ablation --model nanobench-cf21]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import RESULTS, write_result  # noqa: E402

from cfrl.realdata import SHARED_FLIGHTS, judged_window, load_flight, shared_flight  # noqa: E402
from cfrl.realdata import identify as ident  # noqa: E402
from cfrl.sim.effects import FW_THRUST_MAX_N, fw_motor_voltage  # noqa: E402


def airborne(f) -> np.ndarray:
    """Active samples half a second in from take-off and touch-down, 15 cm above the floor."""
    a, b = f.setpoint.window
    m = np.zeros(len(f.t), dtype=bool)
    m[a + 50:b - 50] = True
    return m & (f.truth.pos[:, 2] > f.rest_position()[2] + 0.15)


def identify_all(flights) -> dict:
    out = {}
    for f in flights:
        man = judged_window(f).mask
        air = airborne(f)
        row = {"thrust": {m: ident.thrust_fit(f, air, m).to_dict()
                          for m in ("pwm_quadratic", "voltage_quadratic", "compensated", "stand_cubic")},
               "thrust_curve": ident.thrust_curve_fit(f, air).to_dict(),
               "drag": ident.drag_fit(f, man).to_dict(), "battery": ident.battery_fit(f, man).to_dict(),
               "motor_command_ratio": ident.motor_trim(f, man), "saturation": ident.saturation(f, man),
               "vbat_manoeuvre_v": [float(f.vbat[man].min()), float(f.vbat[man].max())],
               "controller": f.metadata.get("controller_hint")}
        if "controller.cmd_thrust" in f.raw and f.metadata.get("controller_hint") == "pid":
            row["compensation"] = ident.compensation_check(f, man)
        out[f.name] = row
    return out


def _residual(f, model: str) -> tuple[np.ndarray, np.ndarray]:
    m = airborne(f)
    fit = ident.thrust_fit(f, m, model)
    lag = int(round(fit.lag_s / float(np.median(np.diff(f.t)))))
    x = ident._shift(ident.thrust_features(f)[model], lag)[m]
    y = ident.specific_thrust(f)[m]
    return ident._shift(f.vbat, lag)[m], y - fit.gain * x


def plot_battery(flights, out: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    titles = ("thrust from PWM alone (the default sim)", "thrust from the motor voltage P·V (battery term)")
    for ax, model, title in ((axes[0], "pwm_quadratic", titles[0]),
                             (axes[1], "voltage_quadratic", titles[1])):
        for f in flights:
            v, r = _residual(f, model)
            ax.plot(v, r, ".", ms=1.5, alpha=0.4, label=f.name.replace("nanobench_", ""))
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("battery voltage [V]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("specific thrust residual [m/s²]")
    axes[1].legend(fontsize=7, markerscale=6)
    fig.suptitle("battery: the residual of a PWM-only thrust model follows the battery; "
                 "the voltage model's does not", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def plot_thrust_curve(flights, out: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    titles = ("CF2X rotor map in the motor voltage (P·V/4.2)", "the firmware's thrust-stand cubic")
    for ax, model, title in ((axes[0], "voltage_quadratic", titles[0]), (axes[1], "stand_cubic", titles[1])):
        for f in flights:
            m = airborne(f)
            fit = ident.thrust_fit(f, m, model)
            lag = int(round(fit.lag_s / float(np.median(np.diff(f.t)))))
            x = ident._shift(ident.thrust_features(f)[model], lag)[m]
            y = ident.specific_thrust(f)[m]
            vm = ident._shift(f.motors.mean(axis=1) * f.vbat / 65535.0, lag)[m]
            ax.plot(vm, y - fit.gain * x, ".", ms=1.5, alpha=0.4, label=f.name.replace("nanobench_", ""))
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("mean motor voltage P·V/65535 [V]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("specific thrust residual [m/s²]")
    axes[1].legend(fontsize=7, markerscale=6)
    fig.suptitle("thrust against motor voltage: the residual's slope is the curve's missing steepness",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def plot_compensation(flights, out: Path) -> None:
    pid = [f for f in flights if f.metadata.get("controller_hint") == "pid"]
    fig, axes = plt.subplots(1, len(pid), figsize=(4 * len(pid), 4), squeeze=False)
    for ax, f in zip(axes[0], pid, strict=True):
        m = judged_window(f).mask
        cmd = f.raw["controller.cmd_thrust"][m]
        logged = f.motors[m].mean(axis=1)
        comp = np.minimum(ident.logged_from_commanded(cmd[:, None], f.vbat[m])[:, 0], 65535.0)
        cubic = np.minimum(65535.0 * fw_motor_voltage(cmd / 65535.0 * FW_THRUST_MAX_N) / f.vbat[m], 65535.0)
        t = f.t[m]
        ax.plot(t, logged, lw=1.5, label="logged motors (mean of 4)")
        ax.plot(t, comp, lw=0.8, label="quadratic compensation of cmd_thrust")
        ax.plot(t, cubic, lw=0.8, label="2025.12 cubic compensation")
        ax.plot(t, cmd, lw=0.8, alpha=0.7, label="cmd_thrust (uncompensated)")
        ax.set_title(f.name.replace("nanobench_", ""), fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("PWM")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def plot_drag(flights, out: Path) -> None:
    fig, axes = plt.subplots(1, len(flights), figsize=(4 * len(flights), 4), squeeze=False, sharey=True)
    for ax, f in zip(axes[0], flights, strict=True):
        m = judged_window(f).mask
        a = ident.acceleration(f)
        a[:, 2] += ident.GRAVITY
        z = ident.body_z(f.truth.quat)
        resid = (a - np.einsum("ij,ij->i", a, z)[:, None] * z)[m, :2].ravel()
        v = f.truth.vel[m, :2].ravel()
        d = ident.drag_fit(f, m)
        ax.plot(v, resid, ".", ms=1, alpha=0.3)
        vv = np.linspace(v.min(), v.max(), 10)
        ax.plot(vv, -d.k * vv, "r-", label=f"−k·v, k = {d.k:.2f} s⁻¹")
        ax.set_title(f.name.replace("nanobench_", ""), fontsize=9)
        ax.set_xlabel("horizontal velocity [m/s]")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("acceleration not from thrust [m/s²]")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def ablation(flights, model: str) -> dict:
    from cfrl.services.realdata_gap import sim_to_real_gap
    from cfrl.sim.models import load_named
    from cfrl.sim.replay import replay_flight

    named = load_named(model)
    full = named.effects
    m0 = named.model
    variants = {"all effects": (m0, full), "no battery": (m0, dataclasses.replace(full, battery=False)),
                "no compensation": (m0, dataclasses.replace(full, compensation=False)),
                "no drag": (m0, dataclasses.replace(full, drag_k=0.0))}
    if full.compensation_curve == "cubic":
        variants["quadratic compensation"] = (m0, dataclasses.replace(full, compensation_curve="quadratic"))
    if full.thrust_curve_k > 0.0:
        # the rotors on a PWM map again: the identified CF2X map scale (nanobench-cf21-id)
        idm = load_named("nanobench-cf21-id")
        variants["PWM-map rotors, quadratic compensation (nanobench-cf21-id)"] = (idm.model, idm.effects)
    else:
        variants["none"] = (m0, dataclasses.replace(full, battery=False, compensation=False, drag_k=0.0,
                                                    motor_trim=(1.0,) * 4))
    out: dict = {"model": model, "effects": full.to_dict(), "flights": {}}
    for f in flights:
        ctrl = f.metadata.get("controller_hint") or "pid"
        tr = replay_flight(f, [v[0] for v in variants.values()], ctrl, aero=named.aero,
                           effects=[v[1] for v in variants.values()])
        m = judged_window(f).mask
        row = {}
        for j, name in enumerate(variants):
            g = sim_to_real_gap(f.t, f.truth.pos, tr.pos[:, j], f.setpoint.pos, m)
            row[name] = {"path_rms_3d_m": g.path_rms_3d_m,
                         "ratio": {a: g.sim.rmse_m[a] / g.real.rmse_m[a] for a in "xyz"}}
        out["flights"][f.name] = row
        print(f.name, {k: round(v["path_rms_3d_m"], 4) for k, v in row.items()}, flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ablation", action="store_true", help="also replay with each effect switched off")
    ap.add_argument("--model", default="nanobench-cf21")
    args = ap.parse_args()
    load = os.getloadavg()
    flights = [load_flight(shared_flight(n)) for n in SHARED_FLIGHTS]
    data: dict = {"flights": [f.name for f in flights], "identify": identify_all(flights)}
    RESULTS.mkdir(parents=True, exist_ok=True)
    plot_battery(flights, RESULTS / "sim_effects_battery.png")
    plot_compensation(flights, RESULTS / "sim_effects_compensation.png")
    plot_drag(flights, RESULTS / "sim_effects_drag.png")
    plot_thrust_curve(flights, RESULTS / "sim_effects_thrust_curve.png")
    data["plots"] = ["sim_effects_battery.png", "sim_effects_compensation.png", "sim_effects_drag.png",
                     "sim_effects_thrust_curve.png"]
    if args.ablation:
        data["ablation"] = ablation(flights, args.model)
    path = write_result("sim_effects", data, load)
    for name, r in data["identify"].items():
        th = r["thrust"]
        print(f"{name}: thrust residual {th['pwm_quadratic']['rms_residual']:.3f} (PWM) vs "
              f"{th['voltage_quadratic']['rms_residual']:.3f} m/s² (P·V) vs "
              f"{th['stand_cubic']['rms_residual']:.3f} (stand cubic, "
              f"k {r['thrust_curve']['k_per_kg']:.1f}/kg); "
              f"drag k {r['drag']['k']:.2f} s⁻¹; "
              f"saturated {100 * r['saturation']['any']:.1f} %"
              + (f"; compensation RMS {r['compensation']['rms_compensated']:.0f} vs "
                 f"{r['compensation']['rms_uncompensated']:.0f} PWM" if "compensation" in r else ""))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
