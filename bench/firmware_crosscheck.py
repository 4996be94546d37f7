"""Cross-check cfrl's Mellinger stabilizer chain against the firmware's own C, compiled here.

Needs a crazyflie-firmware git checkout (a work tree or a bare mirror; its files are read with
``git show HEAD:…`` into a temporary folder) and gcc.  The C side is the firmware's
``controller_mellinger.c``, ``filter.c`` (the 80 Hz gyro low-pass, as the BMI088 driver
applies it at 1 kHz) and ``power_distribution_quadrotor.c`` (legacy distribution and cap),
called on every tick with the tick number as ``stabilizerStep``, as ``stabilizer.c`` does —
after a STOP too.  The Python side is :class:`cfrl.control.stabilizer.Stabilizer` fed through
:func:`cfrl.firmware.setpoints.for_mellinger`.  The scenario (``crosscheck_common``) chains
every setpoint kind the simulated commander decodes, every yaw mode (absolute, rate,
quaternion, none) and STOP/restart transitions; a second run uses non-default gains.

Battery compensation, which the firmware applies between distribution and cap, is left out
on both sides (cfrl's PWM→RPM map is fitted to compensated motors).

It passes when every control output agrees to 1 int16 unit (truncation at a float32
boundary: cfrl computes in double) and the thrust to 1e-5 relative (to the larger of the
thrust and the hover thrust, the scale float32 rounds the position loop's sum at), the motor PWM to
2 counts (r = roll/2, p = pitch/2 and yaw each carry that unit).  The result goes to
``bench/results/firmware_crosscheck.json``.

Run: .venv/bin/python bench/firmware_crosscheck.py --firmware PATH [--ticks 40000]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from crosscheck_common import (
    CHAIN_FILES,
    CHAIN_SOURCES,
    Tolerance,
    build,
    compare_outputs,
    firmware_version,
    run_c,
    scenario,
    stabilizer_loop,
)
from results_io import write_result

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.stabilizer import Stabilizer
from cfrl.firmware.setpoints import for_mellinger

FILES = {
    **CHAIN_FILES,
    "controller_mellinger.c": "src/modules/src/controller/controller_mellinger.c",
    "controller_mellinger.h": "src/modules/interface/controller/controller_mellinger.h",
    "position_controller.h": "src/modules/interface/controller/position_controller.h",
}
SOURCES = ["controller_mellinger.c", *CHAIN_SOURCES]

HARNESS = r"""
#include "controller_mellinger.h"
#include "filter.h"
#include "power_distribution.h"
void controllerMellingerInit(controllerMellinger_t* self);
void controllerMellinger(controllerMellinger_t* self, control_t *control, const setpoint_t *setpoint,
  const sensorData_t *sensors, const state_t *state, const stabilizerStep_t stabilizerStep);
int main(int argc, char **argv) {
  controllerMellinger_t c; controllerMellingerInit(&c);
  if (argc > 1) {  /* non-default gains, in GAIN_ORDER */
    float g[13]; for (int i = 0; i < 13; i++) sscanf(argv[1 + i], "%f", &g[i]);
    c.kp_xy = g[0]; c.kd_xy = g[1]; c.ki_xy = g[2]; c.kp_z = g[3]; c.kd_z = g[4]; c.ki_z = g[5];
    c.kR_xy = g[6]; c.kw_xy = g[7]; c.ki_m_xy = g[8]; c.kR_z = g[9]; c.kw_z = g[10];
    c.ki_m_z = g[11]; c.kd_omega_rp = g[12];
  }""" + stabilizer_loop("controllerMellinger(&c, &ctl, &sp, &se, &st, (stabilizerStep_t)v[0]);") + r"""
  return 0;
}
"""

GAIN_ORDER = ("kp_xy", "kd_xy", "ki_xy", "kp_z", "kd_z", "ki_z", "kR_xy", "kw_xy", "ki_m_xy",
              "kR_z", "kw_z", "ki_m_z", "kd_omega_rp")
# a second gain set, float32-representable, with the integrators and D term all active
OTHER_GAINS = {"kp_xy": 0.625, "kd_xy": 0.3125, "ki_xy": 0.125, "kp_z": 2.0, "kd_z": 0.5,
               "ki_z": 0.25, "kR_xy": 50000.0, "kw_xy": 15000.0, "ki_m_xy": 250.0,
               "kR_z": 40000.0, "kw_z": 9000.0, "ki_m_z": 800.0, "kd_omega_rp": 300.0}

HOVER_THRUST = FIRMWARE_DEFAULTS.mass * 9.81 * FIRMWARE_DEFAULTS.massThrust  # ≈ 37553 PWM
# controller_mellinger.c clamps its torques at ±32000
TOLERANCE = Tolerance(torque=1.0, thrust_rel=1e-5, motor=2.0, thrust_scale=HOVER_THRUST,
                      torque_limit=32000.0)


def compare(exe: Path, gains: MellingerGains, argv: list[str], ticks: int, seed: int) -> dict:
    rows = scenario(ticks, seed)
    c = run_c(exe, rows, 8, argv)
    stab = Stabilizer("mellinger", gains=gains)
    py = np.empty_like(c)
    for i, r in enumerate(rows):
        stab.tick_count = r.tick
        pwm = stab.tick(for_mellinger(r.sp), r.pos, r.vel, r.quat, r.gyro)
        o = stab.last
        py[i] = (o.thrust, o.roll, o.pitch, o.yaw, *pwm)
    # thrust relative to the larger of the thrust and the hover thrust: the position loop's
    # thrust is a sum of terms of hover size (m·g·massThrust), so float32 rounds it at that
    # scale even where the sum cancels to near 0
    return {"controller_calls": int(sum(1 for r in rows if r.tick % 2 == 0)),
            **compare_outputs(rows, py, c, TOLERANCE)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--firmware", type=Path, required=True, help="crazyflie-firmware git dir")
    ap.add_argument("--ticks", type=int, default=40000)
    ap.add_argument("--no-write", action="store_true", help="print only, write no result file")
    args = ap.parse_args()
    load = os.getloadavg()
    exe = build(args.firmware, Path(tempfile.mkdtemp(prefix="melxc-")), FILES, SOURCES, HARNESS)
    runs = {
        "default_gains": compare(exe, FIRMWARE_DEFAULTS, [], args.ticks, 1),
        "other_gains": compare(
            exe, dataclasses.replace(FIRMWARE_DEFAULTS, **OTHER_GAINS),
            [f"{OTHER_GAINS[k]!r}" for k in GAIN_ORDER], args.ticks, 2),
    }
    ok = all(r["ticks_over_tolerance"] == 0 for r in runs.values())
    for name, r in runs.items():
        print(f"{name}: {r['ticks']} ticks ({r['controller_calls']} controller calls), "
              f"max rel thrust {r['max_rel_thrust_diff']:.2e}, max torque "
              f"{r['max_torque_diff']:.0f} (nonzero in {r['ticks_torque_diff_nonzero']}), "
              f"max motor {r['max_motor_diff']:.0f}, over tolerance {r['ticks_over_tolerance']}")
        if "first_mismatch" in r:
            print("  first mismatch:", r["first_mismatch"])
    if not args.no_write:
        path = write_result("firmware_crosscheck", {
            "firmware": firmware_version(args.firmware),
            "tolerance": TOLERANCE.to_dict(),
            "passed": ok, "runs": runs}, load_before=load)
        print("wrote", path)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
