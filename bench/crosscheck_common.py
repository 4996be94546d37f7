"""What the two controller cross-checks share: the firmware's sources, one scenario, one row.

The scenario is a chain of setpoint segments as cfrl's own commander decoders produce them
from CRTP payloads (every generic type, the legacy rpyt commander in each flight mode, the
high-level commander's full setpoints, the supervisor's level-out, the zeroed "cannot fly"
setpoint), cut by STOPs and restarts, over a drifting state with gyro noise.  The C harness
gets the *firmware* ``setpoint_t`` (the FwSetpoint's modes and fields); the Python side maps
the same FwSetpoint with cfrl's own mapping (``for_mellinger`` / ``for_pid``), so the mapping
is under test too.  Inputs are float32-representable: both sides see what the firmware
stores.

The C prologue below reads one row into ``sp``, ``st`` and ``se`` (raw gyro) — it is our
harness, compiled with the firmware's own files fetched by ``git show`` into a temporary
folder (nothing of the firmware is kept in this repository).
"""

from __future__ import annotations

import math
import struct
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.firmware.commander import FwSetpoint, LegacyDecoder, StabMode, decode_generic
from cfrl.firmware.setpoints import level_out

N_FIELDS = 42
"""tick, 7 modes, pos 3, vel 3, acc 3, attitude 3, rates 3, thrust, body, setpoint quat 4,
state pos 3, vel 3, quat 4 (x y z w), raw gyro 3 (deg/s)."""

C_PROLOGUE = r"""
#include <stdio.h>
#include <math.h>
#include "stabilizer_types.h"
static int read_row(double *v) {
  for (int n = 0; n < 42; n++) if (scanf("%lf", &v[n]) != 1) return 0;
  return 1;
}
static void fill(const double *v, setpoint_t *sp, state_t *st, sensorData_t *se) {
  setpoint_t z = {0}; state_t zs = {0}; sensorData_t ze = {0};
  *sp = z; *st = zs; *se = ze;
  sp->mode.x = (stab_mode_t)v[1]; sp->mode.y = (stab_mode_t)v[2]; sp->mode.z = (stab_mode_t)v[3];
  sp->mode.roll = (stab_mode_t)v[4]; sp->mode.pitch = (stab_mode_t)v[5];
  sp->mode.yaw = (stab_mode_t)v[6]; sp->mode.quat = (stab_mode_t)v[7];
  sp->position.x = v[8]; sp->position.y = v[9]; sp->position.z = v[10];
  sp->velocity.x = v[11]; sp->velocity.y = v[12]; sp->velocity.z = v[13];
  sp->acceleration.x = v[14]; sp->acceleration.y = v[15]; sp->acceleration.z = v[16];
  sp->attitude.roll = v[17]; sp->attitude.pitch = v[18]; sp->attitude.yaw = v[19];
  sp->attitudeRate.roll = v[20]; sp->attitudeRate.pitch = v[21]; sp->attitudeRate.yaw = v[22];
  sp->thrust = v[23]; sp->velocity_body = v[24] != 0;
  sp->attitudeQuaternion.x = v[25]; sp->attitudeQuaternion.y = v[26];
  sp->attitudeQuaternion.z = v[27]; sp->attitudeQuaternion.w = v[28];
  st->position.x = v[29]; st->position.y = v[30]; st->position.z = v[31];
  st->velocity.x = v[32]; st->velocity.y = v[33]; st->velocity.z = v[34];
  float qx = v[35], qy = v[36], qz = v[37], qw = v[38];
  st->attitudeQuaternion.x = qx; st->attitudeQuaternion.y = qy;
  st->attitudeQuaternion.z = qz; st->attitudeQuaternion.w = qw;
  float q0 = qw, q1 = qx, q2 = qy, q3 = qz;  /* the Kalman core's attitude from its quaternion */
  float yaw = atan2f(2*(q1*q2+q0*q3), q0*q0 + q1*q1 - q2*q2 - q3*q3);
  float pitch = asinf(-2*(q1*q3 - q0*q2));
  float roll = atan2f(2*(q2*q3+q0*q1), q0*q0 - q1*q1 - q2*q2 + q3*q3);
  st->attitude.roll = roll*57.29577951308232f; st->attitude.pitch = -pitch*57.29577951308232f;
  st->attitude.yaw = yaw*57.29577951308232f;
}
"""

# The stabilizer chain around any controller: the gyro low-pass, power distribution and cap,
# and the headers they and the controllers include (name in the build folder → firmware path).
CHAIN_FILES = {
    "filter.c": "src/utils/src/filter.c",
    "filter.h": "src/utils/interface/filter.h",
    "power_distribution_quadrotor.c": "src/modules/src/power_distribution_quadrotor.c",
    "power_distribution.h": "src/modules/interface/power_distribution.h",
    "num.h": "src/utils/interface/num.h",
    "stabilizer_types.h": "src/modules/interface/stabilizer_types.h",
    "math3d.h": "src/modules/interface/math3d.h",
    "physicalConstants.h": "src/utils/interface/physicalConstants.h",
    "imu_types.h": "src/hal/interface/imu_types.h",
    "lighthouse_types.h": "src/utils/interface/lighthouse/lighthouse_types.h",
    "platform_defaults.h": "src/platform/interface/platform_defaults.h",
    "platform_defaults_cf2.h": "src/platform/interface/platform_defaults_cf2.h",
}
CHAIN_SOURCES = ["filter.c", "power_distribution_quadrotor.c"]


LEGACY_PRINT = r"""printf("%.9g %d %d %d %d %d %d %d\n", ctl.thrust, ctl.roll, ctl.pitch, ctl.yaw,
           pwm.motors.m1, pwm.motors.m2, pwm.motors.m3, pwm.motors.m4);"""
FORCE_TORQUE_PRINT = r"""printf("%.9g %.9g %.9g %.9g %d %d %d %d\n", ctl.thrustSi, ctl.torqueX,
           ctl.torqueY, ctl.torqueZ, pwm.motors.m1, pwm.motors.m2, pwm.motors.m3, pwm.motors.m4);"""
"""The 8 output columns of a controller in ``controlModeLegacy`` (thrust PWM, int16 torques)
or ``controlModeForceTorque`` (thrust N, torques N·m), then the four motor PWMs."""


def stabilizer_loop(controller_call: str, after_fill: str = "", output: str = LEGACY_PRINT) -> str:
    """C statements: every scenario row through the stabilizer chain as ``stabilizer.c`` runs
    it each tick — the raw gyro through the 80 Hz low-pass at 1 kHz (the BMI088 driver's
    filter), ``controller_call`` (a statement filling ``control_t ctl`` from ``sp``, ``se``,
    ``st`` and the tick ``v[0]``), power distribution and cap — printing thrust, the three
    torques and the four motor PWMs (8 columns, ``output``).  ``after_fill``: statements
    run after the row is read (a harness reading more columns than the common 42)."""
    return r"""
  lpf2pData lpf[3]; for (int i = 0; i < 3; i++) lpf2pInit(&lpf[i], 1000, 80);
  control_t ctl = {0};
  double v[42]; setpoint_t sp; state_t st; sensorData_t se;
  while (read_row(v)) {
    fill(v, &sp, &st, &se);
    """ + after_fill + r"""
    se.gyro.x = lpf2pApply(&lpf[0], (float)v[39]);
    se.gyro.y = lpf2pApply(&lpf[1], (float)v[40]);
    se.gyro.z = lpf2pApply(&lpf[2], (float)v[41]);
    """ + controller_call + r"""
    motors_thrust_uncapped_t unc; motors_thrust_pwm_t pwm;
    powerDistribution(&ctl, &unc);
    powerDistributionCap(&unc, &pwm);
    """ + output + r"""
  }
"""


# What the firmware sources need from the build that we do not compile.
STUBS = {
    "param.h": "#define PARAM_GROUP_START(x)\n#define PARAM_GROUP_STOP(x)\n#define PARAM_ADD(...)\n"
               "#define PARAM_ADD_CORE(...)\n",
    "log.h": "#define LOG_GROUP_START(x)\n#define LOG_GROUP_STOP(x)\n#define LOG_ADD(...)\n"
             "#define LOG_ADD_CORE(...)\n",
    "debug.h": "#define DEBUG_PRINT(...)\n",
    "autoconf.h": "#define CONFIG_PLATFORM_CF2 1\n",
    "commander.h": "",
    "config.h": "",
}


def git_show(firmware: str | Path, rel: str) -> str:
    """One firmware file at HEAD of a git (or bare mirror) checkout."""
    return subprocess.run(["git", "-C", str(firmware), "show", f"HEAD:{rel}"], check=True,
                          capture_output=True, text=True).stdout


def firmware_version(firmware: str | Path) -> str:
    """``git describe`` of the checkout (the firmware release the check ran against)."""
    out = subprocess.run(["git", "-C", str(firmware), "describe", "--tags", "--always"],
                         capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def build(firmware: str | Path, work: Path, files: dict[str, str], sources: list[str],
          harness: str, defines: list[str] | None = None) -> Path:
    """Fetch ``files`` (name → firmware path), write the stubs and harness, compile."""
    work.mkdir(parents=True, exist_ok=True)
    for name, rel in files.items():
        (work / name).write_text(git_show(firmware, rel))
    for name, text in STUBS.items():
        if name not in files:
            (work / name).write_text(text)
    (work / "harness.c").write_text(C_PROLOGUE + harness)
    exe = work / "h"
    subprocess.run(["gcc", "-O0", "-std=gnu11", "-w", f"-I{work}", *(defines or []), "-o",
                    str(exe), str(work / "harness.c"), *(str(work / s) for s in sources), "-lm"],
                   check=True)
    return exe


@dataclass(frozen=True)
class Row:
    """One stabilizer tick: the firmware setpoint and the state the controller sees."""

    tick: int
    kind: str
    sp: FwSetpoint
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    gyro: tuple[float, float, float]


def _f32(x: float) -> float:
    return float(np.float32(x))


def _yaw_quat(yaw_deg: float) -> tuple[float, float, float, float]:
    h = math.radians(yaw_deg) / 2.0
    return (0.0, 0.0, _f32(math.sin(h)), _f32(math.cos(h)))


def _generic(kind: int, fmt: str, *values: float) -> FwSetpoint:
    sp = decode_generic(bytes((kind,)) + struct.pack(fmt, *values))
    assert sp is not None
    return sp


def _full_state(rng: np.random.Generator) -> FwSetpoint:
    mm = [int(v) for v in rng.normal(0, 300, 9)]
    mm[2] = int(1000 + rng.normal(0, 200))
    yaw = rng.uniform(-math.pi / 2, math.pi / 2)  # w stays the largest component
    # the smallest-three encoding of a pure-yaw quaternion (largest component w, index 3)
    qz = math.sin(yaw / 2)
    mag = min(511, int(round(abs(qz) / math.sqrt(0.5) * 511)))
    comp = (3 << 30) | (((1 if qz < 0 else 0) << 9 | mag) << 0)
    rates = [int(v) for v in rng.normal(0, 300, 3)]
    return _generic(6, "<hhhhhhhhhIhhh", *mm, comp, *rates)


SEGMENT_KINDS = (
    "position", "velocity_world", "hover", "zdistance", "manual_angle", "manual_rate",
    "manual_zero", "manual_rate_zero", "legacy_velocity", "legacy_zdistance", "legacy_hover", "full_state",
    "highlevel", "highlevel_yawrate", "level_out", "cannot_fly", "unknown_type",
    "rpyt_angle", "rpyt_rate", "rpyt_plus", "rpyt_althold", "stop",
)
"""``rpyt_plus`` is the plus yaw mode (roll/pitch rotated 45°).  The carefree mode is not a
segment: in 2026.08 it fails ``ASSERT(false)`` in ``yawModeUpdate`` before any setpoint reaches
the controller (``pid_firmware_crosscheck.py`` checks the decoder against the C for it)."""


def segment_setpoint(kind: str, rng: np.random.Generator) -> FwSetpoint:
    """One setpoint of a kind, decoded from its CRTP payload as the simulated firmware does."""
    c = [_f32(v) for v in rng.normal(0, 0.4, 3) + [0, 0, 1.0]]
    v = [_f32(x) for x in rng.normal(0, 0.5, 4)]
    yd = _f32(rng.uniform(-180, 180))
    yr = _f32(rng.normal(0, 60))
    ang = [_f32(x) for x in rng.normal(0, 6, 2)]
    thrust = int(rng.uniform(20000, 50000))
    if kind == "position":
        return _generic(7, "<ffff", *c, yd)
    if kind == "velocity_world":
        return _generic(8, "<ffff", v[0], v[1], v[2], yr)
    if kind == "hover":
        return _generic(10, "<ffff", v[0], v[1], yr, c[2])
    if kind == "zdistance":
        return _generic(9, "<ffff", ang[0], ang[1], yr, c[2])
    if kind == "manual_angle":
        return _generic(11, "<fffHB", ang[0], ang[1], yr, thrust, 0)
    if kind == "manual_rate":
        rates = [_f32(x) for x in rng.normal(0, 40, 2)]
        return _generic(11, "<fffHB", rates[0], rates[1], yr, thrust, 1)
    if kind == "manual_zero":
        return _generic(11, "<fffHB", ang[0], ang[1], yr, 0, 0)
    if kind == "manual_rate_zero":
        rates = [_f32(x) for x in rng.normal(0, 40, 2)]
        return _generic(11, "<fffHB", rates[0], rates[1], yr, 0, 1)
    if kind == "legacy_velocity":
        return _generic(1, "<ffff", v[0], v[1], v[2], yr)
    if kind == "legacy_zdistance":
        return _generic(2, "<ffff", ang[0], ang[1], yr, c[2])
    if kind == "legacy_hover":
        return _generic(5, "<ffff", v[0], v[1], yr, c[2])
    if kind == "full_state":
        return _full_state(rng)
    if kind in ("highlevel", "highlevel_yawrate"):
        a = StabMode.ABS
        sp = FwSetpoint(pos=c, vel=[_f32(x) for x in rng.normal(0, 0.3, 3)],
                        acc=[_f32(x) for x in rng.normal(0, 0.5, 3)], yaw=yd,
                        roll_rate=_f32(rng.normal(0, 20)), pitch_rate=_f32(rng.normal(0, 20)),
                        yaw_rate=yr, mode_x=a, mode_y=a, mode_z=a, mode_yaw=a)
        if kind == "highlevel_yawrate":
            sp.mode_yaw = StabMode.VELOCITY
        return sp
    if kind == "level_out":
        return level_out(_generic(10, "<ffff", v[0], v[1], yr, c[2]))
    if kind == "cannot_fly":
        return FwSetpoint()
    if kind == "unknown_type":
        return decode_generic(bytes((4,)) + bytes(16)) or FwSetpoint()
    if kind.startswith("rpyt"):
        dec = LegacyDecoder()
        dec.thrust_locked = False
        m = dec.modes
        if kind == "rpyt_rate":
            m.roll_angle = m.pitch_angle = False
        elif kind == "rpyt_plus":
            m.yaw_mode = 1
        elif kind == "rpyt_althold":
            m.althold = True
        out = dec.decode(struct.pack("<fffH", ang[0], ang[1], yr, thrust), 2)
        assert out is not None
        return out
    return FwSetpoint()  # stop: type 0


def scenario(n_ticks: int, seed: int, kinds: tuple[str, ...] = SEGMENT_KINDS) -> list[Row]:
    """Chained segments (30–400 ticks each) over every kind, a STOP between some of them."""
    rng = np.random.default_rng(seed)
    pos = np.array([0.0, 0.0, 1.0])
    vel = np.zeros(3)
    roll = pitch = 0.0
    yaw = 170.0
    g = np.zeros(3)
    rows: list[Row] = []
    tick = 0
    order = list(kinds)
    k = 0
    while tick < n_ticks:
        if k % len(order) == 0:
            rng.shuffle(order)
        kind = order[k % len(order)]
        k += 1
        # a STOP then a restart after a third of the segments (the transition under test)
        plan = [(kind, int(rng.integers(30, 400)))]
        if rng.random() < 0.33:
            plan.append(("stop", int(rng.integers(1, 40))))
        for seg_kind, length in plan:
            sp = segment_setpoint(seg_kind, rng)
            for _ in range(length):
                vel = 0.995 * vel + rng.normal(0, 0.02, 3)
                pos = pos + vel * 0.001
                roll = 0.999 * roll + rng.normal(0, 0.3)
                pitch = 0.999 * pitch + rng.normal(0, 0.3)
                yaw = (yaw + rng.normal(0.05, 0.3) + 180.0) % 360.0 - 180.0
                r, p, y = np.radians([roll, pitch, yaw]) / 2
                cr, sr, cp, s_p, cy, sy = (np.cos(r), np.sin(r), np.cos(p), np.sin(p),
                                           np.cos(y), np.sin(y))
                q = (sr * cp * cy - cr * s_p * sy, cr * s_p * cy + sr * cp * sy,
                     cr * cp * sy - sr * s_p * cy, cr * cp * cy + sr * s_p * sy)
                g = 0.99 * g + rng.normal(0, 3.0, 3)
                rows.append(Row(tick, seg_kind, sp, tuple(_f32(x) for x in pos),
                                tuple(_f32(x) for x in vel), tuple(_f32(x) for x in q),
                                tuple(_f32(x) for x in g)))
                tick += 1
                if tick >= n_ticks:
                    return rows
    return rows


def c_line(r: Row) -> str:
    """The row as the C prologue reads it (the firmware setpoint_t, field by field)."""
    sp = r.sp
    quat = _yaw_quat(sp.yaw) if sp.mode_quat == StabMode.ABS else (0.0, 0.0, 0.0, 0.0)
    vals = [r.tick, int(sp.mode_x), int(sp.mode_y), int(sp.mode_z), int(sp.mode_roll),
            int(sp.mode_pitch), int(sp.mode_yaw), int(sp.mode_quat), *sp.pos, *sp.vel, *sp.acc,
            sp.roll, sp.pitch, sp.yaw, sp.roll_rate, sp.pitch_rate, sp.yaw_rate, sp.thrust,
            1 if sp.velocity_body else 0, *quat, *r.pos, *r.vel, *r.quat]
    return " ".join(f"{float(x):.9g}" for x in vals) + " " + " ".join(
        f"{float(x):.9g}" for x in r.gyro)


def run_c(exe: Path, rows: list[Row], width: int, argv: list[str] | None = None) -> np.ndarray:
    """Feed every row to the compiled harness; its output as an (n, width) array."""
    out = subprocess.run([str(exe), *(argv or [])], input="\n".join(c_line(r) for r in rows),
                         capture_output=True, text=True, check=True).stdout.split()
    return np.array(out, dtype=float).reshape(-1, width)


def per_kind(rows: list[Row], bad: np.ndarray) -> Iterator[tuple[str, int, int]]:
    """(kind, ticks, ticks over tolerance) for each segment kind."""
    kinds = np.array([r.kind for r in rows])
    for kind in sorted(set(kinds)):
        sel = kinds == kind
        yield str(kind), int(sel.sum()), int(bad[sel].sum())


@dataclass(frozen=True)
class Tolerance:
    """How far cfrl's stabilizer may be from the firmware's C on one tick: control torques in
    int16 units, thrust relative to the larger of itself and ``thrust_scale`` (PWM; the size of
    the terms the position loop sums, which float32 rounds at), motor PWM in counts.
    ``torque_limit``: the controller's own int16 clamp, to count saturated ticks."""

    torque: float
    thrust_rel: float
    motor: float
    thrust_scale: float
    torque_limit: float

    def to_dict(self) -> dict[str, float]:
        return {"torque_int16": self.torque, "thrust_rel": self.thrust_rel, "motor_pwm": self.motor}


def compare_outputs(rows: list[Row], py: np.ndarray, c: np.ndarray, tol: Tolerance) -> dict[str, Any]:
    """The cross-check figures of two (n, 8) output tables, Python and C: thrust, roll, pitch,
    yaw, m1..m4 per tick; with the first tick over tolerance when there is one."""
    d_abs = np.abs(py[:, 0] - c[:, 0])
    d_thrust = d_abs / np.maximum(np.abs(c[:, 0]), tol.thrust_scale)
    d_torque = np.abs(py[:, 1:4] - c[:, 1:4]).max(axis=1)
    d_motor = np.abs(py[:, 4:] - c[:, 4:]).max(axis=1)
    bad = (d_thrust > tol.thrust_rel) | (d_torque > tol.torque) | (d_motor > tol.motor)
    result: dict[str, Any] = {
        "ticks": len(rows),
        "max_rel_thrust_diff": float(d_thrust.max()),
        "max_abs_thrust_diff_pwm": float(d_abs.max()),
        "max_torque_diff": float(d_torque.max()),
        "ticks_torque_diff_nonzero": int((d_torque > 0).sum()),
        "max_motor_diff": float(d_motor.max()),
        "ticks_thrust_positive": int((c[:, 0] > 0).sum()),
        "ticks_torque_saturated": int((np.abs(c[:, 1:4]).max(axis=1) >= tol.torque_limit).sum()),
        "ticks_over_tolerance": int(bad.sum()),
        "by_kind": {k: {"ticks": n, "over_tolerance": b} for k, n, b in per_kind(rows, bad)},
    }
    if bad.any():
        i = int(np.argmax(bad))
        result["first_mismatch"] = {"tick": rows[i].tick, "kind": rows[i].kind,
                                    "python": py[i].tolist(), "c": c[i].tolist()}
    return result
