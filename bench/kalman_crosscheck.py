"""Cross-check cfrl's Kalman filter port against the firmware's own C, compiled here.

Needs a crazyflie-firmware git checkout (a work tree or a bare mirror; its files are read with
``git show HEAD:…`` into a temporary folder) and gcc.  The C side is the firmware's
``kalman_core.c``, ``mm_position.c``, ``mm_pose.c``, ``mm_flow.c``, ``mm_tof.c`` and
``axis3fSubSampler.c`` (the IMU averaging between predictions), behind a small command
harness of ours; the port runs both ways it can (numba's kernels,
:mod:`cfrl.firmware.kalman_jit`, and the numpy code used without numba).  The stub headers
the C needs (``cf_math.h`` with plain matrix products and libm's float trigonometry in
place of CMSIS-DSP, which the mirror does not carry, ``cfassert.h``, ``static_mem.h``) are
written here.  The Python side is
:mod:`cfrl.firmware.kalman_core` and :mod:`cfrl.firmware.kalman_mm`.

The chain is what ``estimator_kalman.c``'s task does every 1 ms tick: an accelerometer (g)
and a gyro (deg/s) sample, a prediction every 10 ticks from their means (flying and not
flying segments), process noise, the measurements of that tick (external position at 50 Hz,
pose at 20 Hz, flow at 100 Hz, ToF at 40 Hz, each family on and off in segments, with
occasional large attitude errors through the pose and low heights through the flow),
finalisation and the externalised state.  Inputs are float32-representable.  After every
tick both sides print the state, quaternion, covariance and externalised state; the worst
differences are reported (relative to the larger of the value and a floor per quantity:
float32 rounding in different summation orders, carried over the chain).

Run: .venv/bin/python bench/kalman_crosscheck.py --firmware PATH [--ticks 20000]
It writes ``bench/results/kalman_crosscheck.json`` and, with ``--fixture``, the short chain's
C outputs the test suite holds the port to without a firmware checkout
(``tests/firmware/data/kalman_c_fixture.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from crosscheck_common import CHAIN_FILES, build, firmware_version
from kalman_chain import Cmd, chain, run_port

from cfrl.firmware import kalman_core

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "firmware" / "data" / "kalman_c_fixture.json"

FILES = {
    **CHAIN_FILES,
    "kalman_core.c": "src/modules/src/kalman_core/kalman_core.c",
    "kalman_core.h": "src/modules/interface/kalman_core/kalman_core.h",
    "kalman_core_params_defaults.h": "src/modules/interface/kalman_core/kalman_core_params_defaults.h",
    "mm_position.c": "src/modules/src/kalman_core/mm_position.c",
    "mm_position.h": "src/modules/interface/kalman_core/mm_position.h",
    "mm_pose.c": "src/modules/src/kalman_core/mm_pose.c",
    "mm_pose.h": "src/modules/interface/kalman_core/mm_pose.h",
    "mm_flow.c": "src/modules/src/kalman_core/mm_flow.c",
    "mm_flow.h": "src/modules/interface/kalman_core/mm_flow.h",
    "mm_tof.c": "src/modules/src/kalman_core/mm_tof.c",
    "mm_tof.h": "src/modules/interface/kalman_core/mm_tof.h",
    "axis3fSubSampler.c": "src/modules/src/axis3fSubSampler.c",
    "axis3fSubSampler.h": "src/modules/interface/axis3fSubSampler.h",
}
SOURCES = ["kalman_core.c", "mm_position.c", "mm_pose.c", "mm_flow.c", "mm_tof.c",
           "axis3fSubSampler.c"]

# Ours: what kalman_core.h and kalman_core.c include from CMSIS-DSP and the firmware's build.
KALMAN_STUBS = {
    "cf_math.h": r"""#pragma once
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <stdbool.h>
#include "cfassert.h"
typedef float float32_t;
typedef struct { uint16_t numRows; uint16_t numCols; float32_t *pData; } arm_matrix_instance_f32;
#define PI 3.14159265358979f
#define DEG_TO_RAD (PI/180.0f)
#define RAD_TO_DEG (180.0f/PI)
static inline void mat_trans(const arm_matrix_instance_f32 *a, arm_matrix_instance_f32 *b) {
  for (int i = 0; i < a->numRows; i++) for (int j = 0; j < a->numCols; j++)
    b->pData[j * a->numRows + i] = a->pData[i * a->numCols + j];
  b->numRows = a->numCols; b->numCols = a->numRows;
}
static inline void mat_mult(const arm_matrix_instance_f32 *a, const arm_matrix_instance_f32 *b,
                            arm_matrix_instance_f32 *c) {
  for (int i = 0; i < a->numRows; i++) for (int j = 0; j < b->numCols; j++) {
    float s = 0.0f;
    for (int k = 0; k < a->numCols; k++) s += a->pData[i * a->numCols + k] * b->pData[k * b->numCols + j];
    c->pData[i * b->numCols + j] = s;
  }
}
static inline void mat_scale(const arm_matrix_instance_f32 *a, float k, arm_matrix_instance_f32 *b) {
  for (int i = 0; i < a->numRows * a->numCols; i++) b->pData[i] = a->pData[i] * k;
}
static inline float arm_sqrt(float x) { return sqrtf(x); }
static inline float arm_cos_f32(float x) { return cosf(x); }
static inline float arm_sin_f32(float x) { return sinf(x); }
""",
    "cfassert.h": "#pragma once\n#include <stdio.h>\n#include <stdlib.h>\n"
                  "#define ASSERT(e) do { if (!(e)) { fprintf(stderr, \"ASSERT %s:%d\\n\", "
                  "__FILE__, __LINE__); exit(3); } } while (0)\n",
    "static_mem.h": "#pragma once\n#define NO_DMA_CCM_SAFE_ZERO_INIT\n",
}

HARNESS = r"""
#include <stdlib.h>
#include "kalman_core.h"
#include "mm_position.h"
#include "mm_pose.h"
#include "mm_flow.h"
#include "mm_tof.h"
#include "axis3fSubSampler.h"
#include "physicalConstants.h"
void kalmanCoreUpdateWithPosition(kalmanCoreData_t* this, positionMeasurement_t *xyz);
void kalmanCoreUpdateWithPose(kalmanCoreData_t* this, poseMeasurement_t *pose);
void kalmanCoreUpdateWithFlow(kalmanCoreData_t* this, const flowMeasurement_t *flow, const Axis3f *gyro);
void kalmanCoreUpdateWithTof(kalmanCoreData_t* this, tofMeasurement_t *tof);
static kalmanCoreData_t core; static kalmanCoreParams_t par;
static Axis3fSubSampler_t accS, gyroS; static Axis3f accLatest, gyroLatest;
static void dump(void) {
  state_t st = {0};
  kalmanCoreExternalizeState(&core, &st, &accLatest);
  for (int i = 0; i < KC_STATE_DIM; i++) printf("%.9g ", core.S[i]);
  for (int i = 0; i < 4; i++) printf("%.9g ", core.q[i]);
  for (int i = 0; i < KC_STATE_DIM; i++) for (int j = 0; j < KC_STATE_DIM; j++) printf("%.9g ", core.P[i][j]);
  printf("%.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n",
         st.position.x, st.position.y, st.position.z, st.velocity.x, st.velocity.y, st.velocity.z,
         st.acc.x, st.acc.y, st.acc.z, st.attitudeQuaternion.x, st.attitudeQuaternion.y,
         st.attitudeQuaternion.z, st.attitudeQuaternion.w);
}
int main(void) {
  char line[512]; float v[12];
  kalmanCoreDefaultParams(&par);
  while (fgets(line, sizeof line, stdin)) {
    char c = line[0], *p = line + 1, *end;
    for (int n = 0; n < 12; n++) { v[n] = strtof(p, &end); if (end == p) break; p = end; }
    switch (c) {
    case 'i': par.initialX = v[0]; par.initialY = v[1]; par.initialZ = v[2]; par.initialYaw = v[3];
      par.attitudeReversion = v[4]; par.dragB_x = v[6]; par.dragB_y = v[7]; par.dragB_z = v[8];
      kalmanCoreInit(&core, &par, (uint32_t)v[5]);
      axis3fSubSamplerInit(&accS, GRAVITY_MAGNITUDE); axis3fSubSamplerInit(&gyroS, DEG_TO_RAD); break;
    case 'a': { Axis3f s = {.x = v[0], .y = v[1], .z = v[2]};
      axis3fSubSamplerAccumulate(&accS, &s); accLatest = s; } break;
    case 'g': { Axis3f s = {.x = v[0], .y = v[1], .z = v[2]};
      axis3fSubSamplerAccumulate(&gyroS, &s); gyroLatest = s; } break;
    case 'p': axis3fSubSamplerFinalize(&accS); axis3fSubSamplerFinalize(&gyroS);
      kalmanCorePredict(&core, &par, &accS.subSample, &gyroS.subSample, (uint32_t)v[0], v[1] != 0); break;
    case 'n': kalmanCoreAddProcessNoise(&core, &par, (uint32_t)v[0]); break;
    case 'x': { positionMeasurement_t m = {0}; m.x = v[0]; m.y = v[1]; m.z = v[2]; m.stdDev = v[3];
      kalmanCoreUpdateWithPosition(&core, &m); } break;
    case 'o': { poseMeasurement_t m = {0}; m.x = v[0]; m.y = v[1]; m.z = v[2];
      m.quat.x = v[3]; m.quat.y = v[4]; m.quat.z = v[5]; m.quat.w = v[6];
      m.stdDevPos = v[7]; m.stdDevQuat = v[8];
      kalmanCoreUpdateWithPose(&core, &m); } break;
    case 'f': { flowMeasurement_t m = {0}; m.dpixelx = v[0]; m.dpixely = v[1]; m.stdDevX = v[2];
      m.stdDevY = v[3]; m.dt = v[4]; kalmanCoreUpdateWithFlow(&core, &m, &gyroLatest); } break;
    case 't': { tofMeasurement_t m = {0}; m.distance = v[0]; m.stdDev = v[1];
      kalmanCoreUpdateWithTof(&core, &m); } break;
    case 'z': kalmanCoreFinalize(&core); break;
    case 'e': dump(); break;
    }
  }
  return 0;
}
"""

WIDTH = 9 + 4 + 81 + 13
# floors of the relative differences: a quantity's scale below which float32 rounding of the
# larger terms it is summed from dominates: 1 for the state (m, m/s, rad: a velocity near 0 is
# the difference of terms of about 1), the quaternion and the externalised state, the
# firmware's MIN_COVARIANCE for the covariance (whose element i, j is taken relative to
# sqrt(P_ii P_jj))
FLOORS = {"state": 1.0, "quat": 1.0, "cov": 1e-6, "ext": 1.0}
TOL_REL = 1e-4
"""The pass bar: every output within 1e-4 of the larger of itself and its floor.  float32's
epsilon is 1.2e-7; a different summation order of the 9×9 products (numpy's BLAS against the
C's loop) perturbs each result by a few of those, and the filter carries them along the
chain (a contraction: they do not grow without bound)."""


def columns() -> dict[str, slice]:
    return {"state": slice(0, 9), "quat": slice(9, 13), "cov": slice(13, 94), "ext": slice(94, 107)}


def run_c(exe: Path, cmds: list[Cmd]) -> np.ndarray:
    text = "\n".join(c.line() for c in cmds) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    return np.array(out.split(), dtype=float).reshape(-1, WIDTH)


def compare(py: np.ndarray, c: np.ndarray) -> dict[str, Any]:
    """The worst absolute and relative (to max(|c|, floor)) difference per output family."""
    res: dict[str, Any] = {}
    bad = np.zeros(len(c), dtype=bool)
    for name, sl in columns().items():
        d = np.abs(py[:, sl] - c[:, sl])
        scale = np.abs(c[:, sl])
        if name == "cov":
            # a covariance element's scale is sqrt(P_ii P_jj): a small correlation is the
            # difference of terms that large
            diag = np.abs(c[:, sl].reshape(-1, 9, 9)[:, range(9), range(9)])
            scale = np.sqrt(diag[:, :, None] * diag[:, None, :]).reshape(-1, 81)
        rel = d / np.maximum(scale, FLOORS[name])
        bad |= (rel > TOL_REL).any(axis=1) | ~np.isfinite(py[:, sl]).all(axis=1)
        res[name] = {"max_abs_diff": float(d.max()), "max_rel_diff": float(rel.max()),
                     "floor": FLOORS[name]}
    res["ticks"] = int(len(c))
    res["ticks_over_tolerance"] = int(bad.sum())
    if bad.any():
        res["first_mismatch_tick"] = int(np.argmax(bad))
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--firmware", default=os.environ.get(
        "CFRL_FIRMWARE", "/work/.mirror/bitcraze+crazyflie-firmware/repo"))
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--fixture", action="store_true", help="also write the test suite's C fixture")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        work.mkdir(exist_ok=True)
        for name, text in KALMAN_STUBS.items():
            (work / name).write_text(text)
        exe = build(args.firmware, work, FILES, SOURCES, HARNESS)
        runs = []
        paths = [True, False] if kalman_core.kernels() is not None else [False]
        for seed in range(args.seeds):
            cmds = chain(args.ticks, seed)
            c = run_c(exe, cmds)
            for jit in paths:
                # both ways the port runs: numba's kernels, and the numpy code without numba
                kalman_core.USE_JIT = jit
                r = compare(run_port(cmds), c)
                r["seed"] = seed
                r["path"] = "numba" if jit else "numpy"
                r["commands"] = {k: sum(1 for x in cmds if x.op == k) for k in "pnxoftz"}
                runs.append(r)
                print(json.dumps(r))
            kalman_core.USE_JIT = paths[0]
        if args.fixture:
            cmds = chain(600, 1234)
            c = run_c(exe, cmds)
            FIXTURE.parent.mkdir(parents=True, exist_ok=True)
            FIXTURE.write_text(json.dumps({
                "source": "bench/kalman_crosscheck.py --fixture: the firmware's C (kalman_core.c, "
                          "mm_*.c) compiled with gcc, chain(600, 1234)",
                "firmware": firmware_version(args.firmware), "ticks": 600, "seed": 1234,
                "every": 10, "rows": c[::10].tolist()}) + "\n")
    from results_io import write_result
    by_path = {}
    for path in sorted({r["path"] for r in runs}):
        sel = [r for r in runs if r["path"] == path]
        by_path[path] = {
            "worst_rel_diff": {k: max(r[k]["max_rel_diff"] for r in sel) for k in columns()},
            "worst_abs_diff": {k: max(r[k]["max_abs_diff"] for r in sel) for k in columns()}}
    write_result("kalman_crosscheck", {
        "firmware": firmware_version(args.firmware), "ticks_per_seed": args.ticks,
        "seeds": args.seeds, "tolerance_rel": TOL_REL, "by_path": by_path,
        "ticks_over_tolerance": sum(r["ticks_over_tolerance"] for r in runs),
        "passed": all(r["ticks_over_tolerance"] == 0 for r in runs), "runs": runs})
    return 0 if all(r["ticks_over_tolerance"] == 0 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
