"""Cross-check cfrl's Lee stabilizer chain against the firmware's own C, compiled here.

Needs a crazyflie-firmware git checkout (a work tree or a bare mirror; its files are read with
``git show HEAD:…`` into a temporary folder) and gcc.  The C side is the firmware's
``controller_lee.c``, ``filter.c`` (the 80 Hz gyro low-pass at 1 kHz) and
``power_distribution_quadrotor.c`` in ``controlModeForceTorque`` (the mode the Lee sets) with
the cap, called on every tick with the tick number, as ``stabilizer.c`` does — after a STOP
too.  It is built as a default cf2 build is (``CONFIG_ENABLE_THRUST_BAT_COMPENSATED`` with
the default ``CONFIG_CRAZYFLIE_21_PLUS``: ``THRUST_MAX`` 0.12 N, ``THRUST2TORQUE``
0.00699 m, which the force/torque distribution and the Lee's manual thrust read).  The
Python side is :class:`cfrl.control.stabilizer.Stabilizer` on ``lee`` fed through
:func:`cfrl.firmware.setpoints.for_lee`.  The scenario is ``crosscheck_common``'s (every
setpoint kind, STOP/restart), with a jerk on the high-level setpoints (the Lee's one extra
input: the harness reads three more columns); a second run uses non-default parameters with
the position integral on.

Units: the Lee outputs thrust in N and torques in N·m (floats, not int16), so each is compared
in the unit the motors see it in — the PWM counts it adds to one motor in the force/torque
distribution: thrust × ¼ · 65535 / THRUST_MAX, roll and pitch torque × ¼ / (arm·√½) ·
65535 / THRUST_MAX, yaw torque × ¼ / THRUST2TORQUE · 65535 / THRUST_MAX.  It passes when every
torque agrees to 1 such count, the thrust to 1e-5 relative (to the larger of itself and the
hover thrust) and each motor's PWM to 2 counts.  The result goes to
``bench/results/lee_crosscheck.json``; ``--fixture`` writes the C's outputs of a short chain
for ``tests/control/test_lee_port.py``.

Run: .venv/bin/python bench/lee_crosscheck.py --firmware PATH [--ticks 40000]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from crosscheck_common import (
    CHAIN_FILES,
    CHAIN_SOURCES,
    FORCE_TORQUE_PRINT,
    Row,
    Tolerance,
    build,
    c_line,
    compare_outputs,
    firmware_version,
    scenario,
    stabilizer_loop,
)
from results_io import write_result

from cfrl.control.lee import PARAM_NAMES, LeeParams
from cfrl.control.power import ARM_LENGTH, THRUST2TORQUE, THRUST_MAX
from cfrl.control.stabilizer import Stabilizer
from cfrl.firmware.setpoints import for_lee

FILES = {
    **CHAIN_FILES,
    "controller_lee.c": "src/modules/src/controller/controller_lee.c",
    "controller_lee.h": "src/modules/interface/controller/controller_lee.h",
}
SOURCES = ["controller_lee.c", *CHAIN_SOURCES]
DEFINES = ["-DCONFIG_ENABLE_THRUST_BAT_COMPENSATED=1", "-DCONFIG_CRAZYFLIE_21_PLUS=1"]

# the parameters in PARAM_NAMES order, as the C's struct fields
_FIELDS = ("KR.x", "KR.y", "KR.z", "KI.x", "KI.y", "KI.z", "Komega.x", "Komega.y", "Komega.z",
           "J.x", "J.y", "J.z", "Kpos_P.x", "Kpos_P.y", "Kpos_P.z", "Kpos_P_limit",
           "Kpos_D.x", "Kpos_D.y", "Kpos_D.z", "Kpos_D_limit", "Kpos_I.x", "Kpos_I.y",
           "Kpos_I.z", "Kpos_I_limit", "mass")
HARNESS = r"""
#include "math3d.h"  /* struct vec, before the header that uses it */
#include "controller_lee.h"
#include "filter.h"
#include "power_distribution.h"
int main(int argc, char **argv) {
  controllerLee_t c; controllerLeeInit(&c);
  if (argc > 1) {  /* non-default parameters, in PARAM_NAMES order */
    float g[25]; for (int i = 0; i < 25; i++) sscanf(argv[1 + i], "%f", &g[i]);
""" + "".join(f"    c.{f} = g[{i}];\n" for i, f in enumerate(_FIELDS)) + r"""  }
  double jerk[3];""" + stabilizer_loop(
    "controllerLee(&c, &ctl, &sp, &se, &st, (uint32_t)v[0]);",
    after_fill="for (int k = 0; k < 3; k++) if (scanf(\"%lf\", &jerk[k]) != 1) return 1;\n"
               "    sp.jerk.x = jerk[0]; sp.jerk.y = jerk[1]; sp.jerk.z = jerk[2];",
    output=FORCE_TORQUE_PRINT) + r"""
  return 0;
}
"""

OTHER_PARAMS = {"KR_x": 0.009, "KR_y": 0.006, "KR_z": 0.01, "KI_x": 0.02, "KI_y": 0.04,
                "KI_z": 0.01, "Kw_x": 0.0013, "Kw_y": 0.001, "Kw_z": 0.0025, "J_x": 1.8e-5,
                "J_y": 1.5e-5, "J_z": 3.1e-5, "Kpos_Px": 6.0, "Kpos_Py": 8.0, "Kpos_Pz": 9.0,
                "Kpos_P_limit": 0.5, "Kpos_Dx": 3.0, "Kpos_Dy": 5.0, "Kpos_Dz": 4.5,
                "Kpos_D_limit": 0.75, "Kpos_Ix": 0.5, "Kpos_Iy": 0.25, "Kpos_Iz": 1.0,
                "Kpos_I_limit": 1.0, "mass": 0.0325}
"""A second parameter set: every gain changed, the error limits small enough to clamp, and the
position integral on (the C never limits it: ``Kpos_I_limit`` is read nowhere)."""

_ROLL = 0.25 / float(np.float32(0.707106781) * ARM_LENGTH)
COUNTS_PER = np.array([0.25, _ROLL, _ROLL, 0.25 / float(THRUST2TORQUE)]) * 65535.0 / float(THRUST_MAX)
"""PWM counts per N of thrust and per N·m of roll, pitch and yaw torque (the distribution's
share of one motor)."""
HOVER_COUNTS = 0.029 * 9.81 * COUNTS_PER[0]  # ≈ 38 800: the thrust at hover, in counts
TOLERANCE = Tolerance(torque=1.0, thrust_rel=1e-5, motor=2.0, thrust_scale=HOVER_COUNTS,
                      torque_limit=float("inf"))
"""No torque clamp in the Lee: ``ticks_torque_saturated`` counts none."""


def lee_rows(ticks: int, seed: int) -> list[Row]:
    """The common scenario with a jerk (m/s³) on each high-level segment, float32 values."""
    rows = scenario(ticks, seed)
    rng = np.random.default_rng(seed + 100)
    seen: set[int] = set()
    for r in rows:
        if r.kind.startswith("highlevel") and id(r.sp) not in seen:
            seen.add(id(r.sp))
            r.sp.jerk = [float(np.float32(x)) for x in rng.normal(0, 2.0, 3)]
    return rows


def lee_line(r: Row) -> str:
    return c_line(r) + " " + " ".join(f"{float(x):.9g}" for x in r.sp.jerk)


def run_c(exe: Path, rows: list[Row], argv: list[str] | None = None) -> np.ndarray:
    """The C chain's 8 columns per tick: thrust N, torques N·m, motors PWM."""
    out = subprocess.run([str(exe), *(argv or [])], input="\n".join(lee_line(r) for r in rows),
                         capture_output=True, text=True, check=True).stdout.split()
    return np.array(out, dtype=float).reshape(-1, 8)


def run_python(rows: list[Row], params: LeeParams) -> np.ndarray:
    """cfrl's chain on the same rows, the same 8 columns."""
    stab = Stabilizer("lee")
    stab.lee.params = params
    py = np.empty((len(rows), 8))
    for i, r in enumerate(rows):
        stab.tick_count = r.tick
        pwm = stab.tick(for_lee(r.sp), r.pos, r.vel, r.quat, r.gyro)
        o = stab.last
        py[i] = (o.thrust_si, o.torque_x, o.torque_y, o.torque_z, *pwm)
    return py


def in_counts(table: np.ndarray) -> np.ndarray:
    """Thrust and torques in the motor PWM counts they stand for (the motors as they are)."""
    out = table.copy()
    out[:, :4] = table[:, :4] * COUNTS_PER
    return out


def compare(exe: Path, params: LeeParams, argv: list[str], ticks: int, seed: int) -> dict:
    rows = lee_rows(ticks, seed)
    c = run_c(exe, rows, argv)
    py = run_python(rows, params)
    d_si = np.abs(py[:, :4] - c[:, :4])
    return {"controller_calls": int(sum(1 for r in rows if r.tick % 2 == 0)),
            "max_abs_thrust_diff_n": float(d_si[:, 0].max()),
            "max_abs_torque_diff_nm": float(d_si[:, 1:].max()),
            "ticks_exact": int((d_si.max(axis=1) == 0).sum()),
            **compare_outputs(rows, in_counts(py), in_counts(c), TOLERANCE)}


def param_argv(params: LeeParams) -> list[str]:
    return [repr(float(getattr(params, n))) for n in PARAM_NAMES]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--firmware", type=Path, required=True, help="crazyflie-firmware git dir")
    ap.add_argument("--ticks", type=int, default=40000)
    ap.add_argument("--no-write", action="store_true", help="print only, write no result file")
    ap.add_argument("--fixture", type=Path, help="also write the C outputs of a short chain here")
    args = ap.parse_args()
    load = os.getloadavg()
    exe = build(args.firmware, Path(tempfile.mkdtemp(prefix="leexc-")), FILES, SOURCES, HARNESS,
                DEFINES)
    other = dataclasses.replace(LeeParams(), **OTHER_PARAMS)
    runs = {
        "default_params": compare(exe, LeeParams(), [], args.ticks, 1),
        "other_params": compare(exe, other, param_argv(other), args.ticks, 2),
    }
    ok = all(r["ticks_over_tolerance"] == 0 for r in runs.values())
    for name, r in runs.items():
        print(f"{name}: {r['ticks']} ticks ({r['controller_calls']} controller calls), exact "
              f"{r['ticks_exact']}, max thrust {r['max_abs_thrust_diff_n']:.3g} N, max torque "
              f"{r['max_abs_torque_diff_nm']:.3g} N·m = {r['max_torque_diff']:.3g} counts, "
              f"max motor {r['max_motor_diff']:.0f}, over tolerance {r['ticks_over_tolerance']}")
        if "first_mismatch" in r:
            print("  first mismatch:", r["first_mismatch"])
    if args.fixture:
        write_fixture(exe, args.fixture, args.firmware)
    if not args.no_write:
        path = write_result("lee_crosscheck", {
            "firmware": firmware_version(args.firmware),
            "units": "thrust and torques in the motor PWM counts they stand for (see the bench)",
            "tolerance": {"torque_counts": TOLERANCE.torque, "thrust_rel": TOLERANCE.thrust_rel,
                          "motor_pwm": TOLERANCE.motor},
            "passed": ok, "runs": runs}, load_before=load)
        print("wrote", path)
    return 0 if ok else 1


FIXTURE_RUNS = (("default_params", 11, 8000, None), ("other_params", 12, 6000, OTHER_PARAMS))
"""(name, seed, ticks, parameters) of the chains the fixture holds: each covers every segment
kind of the scenario."""
FIXTURE_EVERY = 19
"""Every 19th tick's outputs are kept (odd and even ticks both; some 40 kB of JSON)."""


def write_fixture(exe: Path, path: Path, firmware: Path) -> None:
    """The C's outputs on the fixture chains, every FIXTURE_EVERY-th tick, as JSON."""
    out: dict = {"firmware": firmware_version(firmware), "every": FIXTURE_EVERY, "runs": {}}
    for name, seed, ticks, params in FIXTURE_RUNS:
        p = dataclasses.replace(LeeParams(), **(params or {}))
        c = run_c(exe, lee_rows(ticks, seed), param_argv(p) if params else [])
        out["runs"][name] = {"seed": seed, "ticks": ticks,
                             "c": [[float(f"{x:.8g}") for x in row] for row in c[::FIXTURE_EVERY]]}
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print("wrote", path)


if __name__ == "__main__":
    sys.exit(main())
