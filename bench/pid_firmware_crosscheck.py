"""Cross-check cfrl's PID port against the firmware's controller_pid.c & co, compiled with gcc.

Needs a crazyflie-firmware git checkout (read with ``git show HEAD:…``; the sources are used
in a temporary folder, never copied into cfrl) and gcc.  The C side is the stabilizer chain
around ``controller_pid.c``: the 80 Hz gyro low-pass (``filter.c``), the controller on every
tick, the legacy power distribution and cap.  The Python side is
:class:`cfrl.control.stabilizer.Stabilizer` ("pid") fed through
:func:`cfrl.firmware.setpoints.for_pid`.  Both see the same chained scenario of
``crosscheck_common`` (every setpoint kind the commander decodes — position, velocity, hover,
z-distance, manual attitude and rate modes, legacy rpyt in angle/rate/plus-mode/althold,
full state, high-level, level-out — every yaw mode, STOP/restart transitions), once at the
defaults and once with the attitude/rate filters on and yawMaxDelta 30.  Tolerances as in
``firmware_crosscheck.py``: 1 int16 unit, 1e-5 relative thrust (to the larger of the thrust
and the base thrust), 2 motor counts.

The legacy decoder itself (``rpyt_decoder``) is checked against ``crtp_commander_rpyt.c``
compiled the same way: random packets over every ``flightmode`` setting (yaw mode carefree,
plus, X and an unknown value; angle/rate per axis; althold, poshold, posSet) and commander
priority, one decoder state carried from packet to packet as on the drone, each packet
decoded into a zeroed ``setpoint_t``.  Where the C fails its ``ASSERT`` (the harness's
``assertFail`` prints the line and jumps back; both sides then restart as a reset does),
:class:`~cfrl.firmware.commander.LegacyDecoder` must raise ``FirmwareAssert`` at the same line;
elsewhere every mode must match and every float be within 1 float32 ulp.  Carefree has no
controller segment: in 2026.08 no carefree setpoint ever reaches a controller.  The result
goes to ``bench/results/pid_firmware_crosscheck.json``.

Run: .venv/bin/python bench/pid_firmware_crosscheck.py --firmware PATH [--ticks 40000]
[--packets 20000]
"""

import argparse
import math
import os
import struct
import subprocess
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

from cfrl.control.stabilizer import Stabilizer
from cfrl.firmware.cfassert import RPYT_CAREFREE_LINE, FirmwareAssert
from cfrl.firmware.commander import FwSetpoint, LegacyDecoder
from cfrl.firmware.setpoints import for_pid

FILES = {
    **CHAIN_FILES,
    "controller_pid.c": "src/modules/src/controller/controller_pid.c",
    "position_controller_pid.c": "src/modules/src/controller/position_controller_pid.c",
    "attitude_pid_controller.c": "src/modules/src/controller/attitude_pid_controller.c",
    "pid.c": "src/utils/src/pid.c",
    "pid.h": "src/utils/interface/pid.h",
    "num.c": "src/utils/src/num.c",
    "controller_pid.h": "src/modules/interface/controller/controller_pid.h",
    "position_controller.h": "src/modules/interface/controller/position_controller.h",
    "attitude_controller.h": "src/modules/interface/controller/attitude_controller.h",
}
PID_CALL = "controllerPid(&ctl, &sp, &se, &st, (stabilizerStep_t)v[0]);"
HARNESS = r"""
#include "controller_pid.h"
#include "filter.h"
#include "power_distribution.h"
int main(void) {
  controllerPidInit();""" + stabilizer_loop(PID_CALL) + r"""
  return 0;
}
"""


RPYT_FILES = {
    **FILES,
    "crtp_commander_rpyt.c": "src/modules/src/crtp_commander_rpyt.c",
    "crtp_commander.h": "src/modules/interface/crtp_commander.h",
    "crtp.h": "src/modules/interface/crtp.h",
    "commander.h": "src/modules/interface/commander.h",
    "cfassert.h": "src/utils/interface/cfassert.h",
}
RPYT_HARNESS = r"""
#include <setjmp.h>
#include <string.h>
#include "FreeRTOS.h"
static int priority;
int commanderGetActivePriority(void) { return priority; }
void positionControllerResetAllPID(float x, float y, float z) {}
void positionControllerResetAllfilters() {}
static jmp_buf failed;
void assertFail(char *exp, char *file, int line) { printf("A %d\n", line); longjmp(failed, 1); }
#include "crtp_commander_rpyt.c"
int main(void) {
  double v[12];
  while (1) {
    for (int n = 0; n < 12; n++) if (scanf("%lf", &v[n]) != 1) return 0;
    struct CommanderCrtpLegacyValues in = {(float)v[0], (float)v[1], (float)v[2], (uint16_t)v[3]};
    CRTPPacket pk; memset(&pk, 0, sizeof(pk));
    pk.size = sizeof(in); memcpy(pk.data, &in, sizeof(in));
    yawMode = (YawModeType)v[4]; stabilizationModeRoll = (RPYType)v[5];
    stabilizationModePitch = (RPYType)v[6]; stabilizationModeYaw = (RPYType)v[7];
    altHoldMode = v[8] != 0; posHoldMode = v[9] != 0; posSetMode = v[10] != 0;
    priority = (int)v[11];
    setpoint_t sp; memset(&sp, 0, sizeof(sp));
    if (setjmp(failed)) { thrustLocked = true; modeSet = false; continue; }  /* the reset */
    crtpCommanderRpytDecodeSetpoint(&sp, &pk);
    printf("S %d %d %d %d %d %d %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n",
           sp.mode.x, sp.mode.y, sp.mode.z, sp.mode.roll, sp.mode.pitch, sp.mode.yaw,
           sp.position.x, sp.position.y, sp.position.z, sp.velocity.x, sp.velocity.y,
           sp.velocity.z, sp.attitude.roll, sp.attitude.pitch, sp.attitude.yaw,
           sp.attitudeRate.roll, sp.attitudeRate.pitch, sp.attitudeRate.yaw, sp.thrust);
  }
}
"""
RPYT_STUBS = {"FreeRTOS.h": '#include "cfassert.h"\n', "param.h": (
    "#define PARAM_GROUP_START(x)\n#define PARAM_GROUP_STOP(x)\n#define PARAM_ADD(...)\n"
    "#define PARAM_ADD_CORE(...)\n")}
YAW_MODES = (0, 1, 2, 7)
"""Carefree, plus, X and a value no case names (the C's default: X)."""


def _ulps(a: float, b: float) -> float:
    """|a − b| in float32 ulps of the larger magnitude (0 when equal)."""
    if a == b:
        return 0.0
    m = max(abs(a), abs(b))
    return abs(a - b) / float(np.spacing(np.float32(m)))


def _py_row(sp: FwSetpoint) -> list[float]:
    return [int(sp.mode_x), int(sp.mode_y), int(sp.mode_z), int(sp.mode_roll),
            int(sp.mode_pitch), int(sp.mode_yaw), *sp.pos, *sp.vel, sp.roll, sp.pitch, sp.yaw,
            sp.roll_rate, sp.pitch_rate, sp.yaw_rate, sp.thrust]


def compare_decoder(firmware: Path, packets: int, seed: int) -> dict:
    """``LegacyDecoder`` against the compiled ``crtpCommanderRpytDecodeSetpoint`` (module doc)."""
    work = Path(tempfile.mkdtemp(prefix="pidxc-rpyt-"))
    for name, text in RPYT_STUBS.items():
        (work / name).write_text(text)
    files = {k: v for k, v in RPYT_FILES.items() if k not in RPYT_STUBS}
    exe = build(firmware, work, files, [], RPYT_HARNESS)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(packets):
        roll, pitch, yaw = (float(np.float32(x)) for x in rng.normal(0, 20, 3))
        thrust = int(rng.choice([0, 500, int(rng.integers(1000, 65536))], p=[0.2, 0.1, 0.7]))
        rows.append([roll, pitch, yaw, thrust, int(rng.choice(YAW_MODES)),
                     *(int(x) for x in rng.integers(0, 2, 3)),
                     *(int(x) for x in rng.random(3) < 0.2), int(rng.choice([0, 1, 2]))])
    out = subprocess.run([str(exe)], input="\n".join(" ".join(str(x) for x in r) for r in rows),
                         capture_output=True, text=True, check=True).stdout.splitlines()
    dec = LegacyDecoder()
    by_mode = {m: {"packets": 0, "c_asserts": 0, "py_asserts": 0, "mismatches": 0}
               for m in YAW_MODES}
    max_ulps = 0.0
    c_lines: set[int] = set()
    first_mismatch = None
    for r, line in zip(rows, out, strict=True):
        m = dec.modes
        m.yaw_mode, m.roll_angle, m.pitch_angle, m.yaw_angle = r[4], r[5] == 1, r[6] == 1, r[7] == 1
        m.althold, m.poshold, m.pos_set = bool(r[8]), bool(r[9]), bool(r[10])
        k = by_mode[r[4]]
        k["packets"] += 1
        c = line.split()
        try:
            sp = dec.decode(struct.pack("<fffH", r[0], r[1], r[2], r[3]), r[11])
            py_line = None
        except FirmwareAssert as exc:
            sp, py_line = None, exc.line
            k["py_asserts"] += 1
            dec = LegacyDecoder()  # the reset: the decoder's state starts over, as the C's
        if c[0] == "A":
            k["c_asserts"] += 1
            c_lines.add(int(c[1]))
            ok = py_line == int(c[1])
        elif sp is None:
            ok = False
        else:
            cv = [float(x) for x in c[1:]]
            pv = _py_row(sp)
            ok = cv[:6] == pv[:6]
            worst = max(_ulps(float(np.float32(p)), float(np.float32(x)))
                        for p, x in zip(pv[6:], cv[6:], strict=True))
            max_ulps = max(max_ulps, worst)
            ok = ok and worst <= 1.0
        if not ok:
            k["mismatches"] += 1
            if first_mismatch is None:
                first_mismatch = {"row": r, "c": line,
                                  "python": "assert" if sp is None else _py_row(sp)}
    result = {"packets": packets, "assert_line": int(RPYT_CAREFREE_LINE),
              "c_assert_lines": sorted(c_lines),
              "by_yaw_mode": {str(m): v for m, v in by_mode.items()},
              "max_float_diff_ulps": max_ulps,
              "mismatches": sum(v["mismatches"] for v in by_mode.values())}
    if first_mismatch is not None:
        result["first_mismatch"] = first_mismatch
    return result


SOURCES = ["controller_pid.c", "position_controller_pid.c", "attitude_pid_controller.c", "pid.c",
           "num.c", *CHAIN_SOURCES]
# thrust relative to the larger of the thrust and the PID's base thrust (posCtlPid.thrustBase,
# 36000): the position loop sums terms of that size; attitude_pid_controller.c saturates its
# int16 outputs at ±32767
TOLERANCE = Tolerance(torque=1.0, thrust_rel=1e-5, motor=2.0, thrust_scale=36000.0,
                      torque_limit=32767.0)


def compare(exe: Path, params: dict, ticks: int, seed: int) -> dict:
    rows = scenario(ticks, seed)
    c = run_c(exe, rows, 8)
    stab = Stabilizer("pid")
    for k, v in params.items():
        stab.pid.set_param(k, v)
    stab.pid.reset()
    py = np.empty_like(c)
    for i, r in enumerate(rows):
        stab.tick_count = r.tick
        x, y, z, w = r.quat
        yaw = math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
        pwm = stab.tick(for_pid(r.sp, yaw), r.pos, r.vel, r.quat, r.gyro)
        o = stab.last
        py[i] = (o.thrust, o.roll, o.pitch, o.yaw, *pwm)
    return compare_outputs(rows, py, c, TOLERANCE)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--firmware", type=Path, required=True, help="crazyflie-firmware git dir")
    ap.add_argument("--ticks", type=int, default=40000)
    ap.add_argument("--packets", type=int, default=20000, help="legacy packets for rpyt_decoder")
    ap.add_argument("--no-write", action="store_true", help="print only, write no result file")
    args = ap.parse_args()
    load = os.getloadavg()
    configs = {
        "defaults": ([], {}),
        "filters_on_yawMaxDelta30": (
            ["-DATTITUDE_LPF_ENABLE=true", "-DATTITUDE_RATE_LPF_ENABLE=true",
             "-DYAW_MAX_DELTA=30.0f"],
            {"pid_attitude.attFiltEn": 1, "pid_rate.rateFiltEn": 1,
             "pid_attitude.yawMaxDelta": 30.0}),
    }
    runs = {}
    for seed, (name, (defines, params)) in enumerate(configs.items(), start=1):
        exe = build(args.firmware, Path(tempfile.mkdtemp(prefix=f"pidxc-{name}-")), FILES,
                    SOURCES, HARNESS, defines)
        runs[name] = r = compare(exe, params, args.ticks, seed)
        print(f"{name}: {r['ticks']} ticks, max rel thrust {r['max_rel_thrust_diff']:.2e}, "
              f"max torque {r['max_torque_diff']:.0f} (nonzero in "
              f"{r['ticks_torque_diff_nonzero']}), max motor {r['max_motor_diff']:.0f}, "
              f"over tolerance {r['ticks_over_tolerance']}")
        if "first_mismatch" in r:
            print("  first mismatch:", r["first_mismatch"])
    decoder = compare_decoder(args.firmware, args.packets, seed=7)
    print(f"rpyt_decoder: {decoder['packets']} packets, by yaw mode {decoder['by_yaw_mode']}, "
          f"max float diff {decoder['max_float_diff_ulps']:.1f} ulp, "
          f"mismatches {decoder['mismatches']}")
    if "first_mismatch" in decoder:
        print("  first mismatch:", decoder["first_mismatch"])
    ok = all(r["ticks_over_tolerance"] == 0 for r in runs.values()) and decoder["mismatches"] == 0
    if not args.no_write:
        path = write_result("pid_firmware_crosscheck", {
            "firmware": firmware_version(args.firmware),
            "tolerance": TOLERANCE.to_dict(),
            "passed": ok, "runs": runs, "rpyt_decoder": decoder}, load_before=load)
        print("wrote", path)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
