"""Cross-check cfrl's Brescianini stabilizer chain against the firmware's own C, compiled here.

As ``lee_crosscheck.py`` (the same scenario, units and tolerance: thrust and torques in the
motor PWM counts they stand for, the force/torque distribution of a default cf2 build), for
``controller_brescianini.c`` (``stabilizer.controller`` 4): its rate loop runs every tick, its
position/attitude loop every tenth.  Its parameters are file-scope statics, so the harness
includes the controller's C file into its own translation unit to set them (a build folder
under /tmp; nothing of the firmware is kept), and compiles ``num.c`` for ``constrain``.  A
second run changes every ``ctrlAtt`` parameter, with the mixing of the reduced and full
attitude errors on (``mixing_factor`` 0.5) and a stiff altitude loop that reaches the
collective limit; a third flies the gyro 40 times the scenario's, past the rate heuristic
and limits.  The result goes to ``bench/results/brescianini_crosscheck.json``;
``--fixture`` writes the C's outputs of short chains for ``tests/control/test_brescianini_port.py``.

Run: .venv/bin/python bench/brescianini_crosscheck.py --firmware PATH [--ticks 40000]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from crosscheck_common import (
    CHAIN_FILES,
    CHAIN_SOURCES,
    FORCE_TORQUE_PRINT,
    Row,
    build,
    compare_outputs,
    firmware_version,
    run_c,
    scenario,
    stabilizer_loop,
)
from lee_crosscheck import DEFINES, TOLERANCE, in_counts
from results_io import write_result

from cfrl.control.brescianini import PARAM_NAMES, BrescianiniParams
from cfrl.control.stabilizer import Stabilizer
from cfrl.firmware.setpoints import CONTROLLER_SETPOINTS

FILES = {
    **CHAIN_FILES,
    "controller_brescianini.c": "src/modules/src/controller/controller_brescianini.c",
    "controller_brescianini.h": "src/modules/interface/controller/controller_brescianini.h",
    "num.c": "src/utils/src/num.c",
}
SOURCES = [*CHAIN_SOURCES, "num.c"]
_STATICS = ("tau_xy", "zeta_xy", "tau_z", "zeta_z", "tau_rp", "mixing_factor",
            "thrust_reduction_fairness")
"""The C's statics behind PARAM_NAMES (``coll_fairness`` is ``thrust_reduction_fairness``)."""
HARNESS = r"""
#include "controller_brescianini.c"
#include "filter.h"
#include "power_distribution.h"
int main(int argc, char **argv) {
  if (argc > 1) {  /* non-default parameters, in PARAM_NAMES order */
    float g[7]; for (int i = 0; i < 7; i++) sscanf(argv[1 + i], "%f", &g[i]);
""" + "".join(f"    {n} = g[{i}];\n" for i, n in enumerate(_STATICS)) + r"""  }
  controllerBrescianiniInit();""" + stabilizer_loop(
    "controllerBrescianini(&ctl, &sp, &se, &st, (stabilizerStep_t)v[0]);",
    output=FORCE_TORQUE_PRINT) + r"""
  return 0;
}
"""
FAST = 40.0
"""The gyro of the ``fast_rotation`` run, times the scenario's: rates of some 15 rad/s, past
the C's reversal heuristic (12 rad/s roll/pitch, 5 rad/s yaw) and its rate limits."""


def rows_for(name: str, ticks: int, seed: int) -> list[Row]:
    """The scenario of a run; ``fast_rotation`` with the gyro scaled by :data:`FAST`."""
    rows = scenario(ticks, seed)
    if name != "fast_rotation":
        return rows
    return [dataclasses.replace(r, gyro=tuple(float(np.float32(g * FAST)) for g in r.gyro))
            for r in rows]


OTHER_PARAMS = {"tau_xy": 0.4, "zeta_xy": 0.7, "tau_z": 0.12, "zeta_z": 0.6, "tau_rp": 0.2,
                "mixing_factor": 0.5, "coll_fairness": 0.6}


def run_python(rows: list[Row], params: BrescianiniParams) -> np.ndarray:
    stab = Stabilizer("brescianini")
    stab.brescianini.params = params
    to_sp = CONTROLLER_SETPOINTS["brescianini"]
    py = np.empty((len(rows), 8))
    for i, r in enumerate(rows):
        stab.tick_count = r.tick
        pwm = stab.tick(to_sp(r.sp, 0.0), r.pos, r.vel, r.quat, r.gyro)
        o = stab.last
        py[i] = (o.thrust_si, o.torque_x, o.torque_y, o.torque_z, *pwm)
    return py


def param_argv(params: BrescianiniParams) -> list[str]:
    return [repr(float(getattr(params, n))) for n in PARAM_NAMES]


def compare(exe: Path, params: BrescianiniParams, argv: list[str], ticks: int, seed: int,
            name: str = "") -> dict:
    rows = rows_for(name, ticks, seed)
    c = run_c(exe, rows, 8, argv)
    py = run_python(rows, params)
    d_si = np.abs(py[:, :4] - c[:, :4])
    out = {"outer_loop_calls": int(sum(1 for r in rows if r.tick % 10 == 0)),
           "max_abs_thrust_diff_n": float(d_si[:, 0].max()),
           "max_abs_torque_diff_nm": float(d_si[:, 1:].max()),
           "ticks_exact": int((d_si.max(axis=1) == 0).sum()),
           **compare_outputs(rows, in_counts(py), in_counts(c), TOLERANCE)}
    if name == "fast_rotation":
        out.update(relative_torque_check(rows, py, c))
    return out


TORQUE_REL = 2e-6
"""The fast run's torques, relative: cfrl's gyro low-pass (:class:`cfrl.control.filters.
Lpf2p`) runs in double where ``filter.c`` runs in float, a few float32 ulps of a 15 rad/s rate,
which the rate loop's ``J/tau_yaw_rate`` turns into torques of ~1e6 counts (far past what the
motors give, which saturate) off by about one count: 1 count or 2e-6 of the torque."""


def relative_torque_check(rows: list[Row], py: np.ndarray, c: np.ndarray) -> dict:
    """Torques within max(1 count, TORQUE_REL × |torque|), motors within 2 counts."""
    pc, cc = in_counts(py), in_counts(c)
    d = np.abs(pc[:, 1:4] - cc[:, 1:4])
    allowed = np.maximum(TOLERANCE.torque, TORQUE_REL * np.abs(cc[:, 1:4]))
    bad = (d > allowed).any(axis=1) | (np.abs(pc[:, 4:] - cc[:, 4:]).max(axis=1) > TOLERANCE.motor)
    rel = d / np.maximum(np.abs(cc[:, 1:4]), 1.0 / TORQUE_REL)  # of the torques past 5e5 counts
    return {"torque_rel_tolerance": TORQUE_REL, "max_rel_torque_diff": float(rel.max()),
            "ticks_over_absolute_tolerance": compare_outputs(rows, pc, cc, TOLERANCE)["ticks_over_tolerance"],
            "ticks_over_tolerance": int(bad.sum())}


FIXTURE_RUNS = (("default_params", 31, 6000, None), ("other_params", 32, 6000, OTHER_PARAMS),
                ("fast_rotation", 33, 3000, None))
FIXTURE_EVERY = 19


def write_fixture(exe: Path, path: Path, firmware: Path) -> None:
    """The C's outputs on the fixture chains, every FIXTURE_EVERY-th tick, as JSON."""
    out: dict = {"firmware": firmware_version(firmware), "every": FIXTURE_EVERY, "runs": {}}
    for name, seed, ticks, params in FIXTURE_RUNS:
        p = dataclasses.replace(BrescianiniParams(), **(params or {}))
        c = run_c(exe, rows_for(name, ticks, seed), 8, param_argv(p) if params else [])
        out["runs"][name] = {"seed": seed, "ticks": ticks,
                             "c": [[float(f"{x:.8g}") for x in row] for row in c[::FIXTURE_EVERY]]}
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print("wrote", path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--firmware", type=Path, required=True, help="crazyflie-firmware git dir")
    ap.add_argument("--ticks", type=int, default=40000)
    ap.add_argument("--no-write", action="store_true", help="print only, write no result file")
    ap.add_argument("--fixture", type=Path, help="also write the C outputs of short chains here")
    args = ap.parse_args()
    load = os.getloadavg()
    exe = build(args.firmware, Path(tempfile.mkdtemp(prefix="brexc-")), FILES, SOURCES, HARNESS,
                DEFINES)
    other = dataclasses.replace(BrescianiniParams(), **OTHER_PARAMS)
    runs = {"default_params": compare(exe, BrescianiniParams(), [], args.ticks, 1),
            "other_params": compare(exe, other, param_argv(other), args.ticks, 2),
            "fast_rotation": compare(exe, BrescianiniParams(), [], args.ticks, 3, "fast_rotation")}
    ok = all(r["ticks_over_tolerance"] == 0 for r in runs.values())
    for name, r in runs.items():
        print(f"{name}: {r['ticks']} ticks, exact {r['ticks_exact']}, max thrust "
              f"{r['max_abs_thrust_diff_n']:.3g} N, max torque {r['max_abs_torque_diff_nm']:.3g} "
              f"N·m = {r['max_torque_diff']:.3g} counts, max motor {r['max_motor_diff']:.0f}, "
              f"over tolerance {r['ticks_over_tolerance']}")
        if "first_mismatch" in r:
            print("  first mismatch:", r["first_mismatch"])
    if args.fixture:
        write_fixture(exe, args.fixture, args.firmware)
    if not args.no_write:
        path = write_result("brescianini_crosscheck", {
            "firmware": firmware_version(args.firmware),
            "units": "thrust and torques in the motor PWM counts they stand for (lee_crosscheck.py)",
            "tolerance": {"torque_counts": TOLERANCE.torque, "thrust_rel": TOLERANCE.thrust_rel,
                          "motor_pwm": TOLERANCE.motor},
            "passed": ok, "runs": runs}, load_before=load)
        print("wrote", path)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
