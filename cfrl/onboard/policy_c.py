"""``policy.h`` / ``policy.c``: a low-level policy as plain float32 C.

The C holds no firmware types: arrays in, arrays out, so the same file compiles on the host
(the equality tests call it through ctypes) and in the firmware app.  SI units throughout
(m, m/s, rad/s, PWM counts); the app converts the firmware's degrees at its boundary.

API (``H`` = history length, ``OBS`` = 18 + 4·H):

- ``cfrl_policy_observe(pos, target, quat_xyzw, vel, omega, history, obs)``: the actor's input
  as :func:`cfrl.rl.hover.lowlevel_env.actor_observation` builds it;
- ``cfrl_policy_act(obs, action)``: the MLP forward pass, the action clipped to [−1, 1];
- ``cfrl_policy_push_history(history, action)``: newest first, as ``LowLevelPolicy.act`` does;
- ``cfrl_policy_motor_pwm`` (pure-rl) or ``cfrl_policy_rate_command`` (rates): the action
  mapped as ``LowLevelPolicy.motor_pwm`` / ``rate_command`` map it.

The forward pass runs in float32 (the STM32F405 has a single-precision FPU; double is
emulated in software), accumulating each dot product in input order then adding the bias;
Python's :class:`~cfrl.rl.common.policy.Mlp` computes in float64, so the two agree to float32
rounding, not bit for bit (the tests state the worst difference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrl.control.power import PWM_MAX
from cfrl.errors import ArtifactError
from cfrl.rl.hover.lowlevel_env import MANUAL_THRUST_MAX, MANUAL_THRUST_MIN
from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy

APPROACHES = ("rates", "pure-rl")
"""The approaches whose actions the firmware can execute from an out-of-tree controller."""


def c_float(v: float) -> str:
    """A float32 literal that reads back to the same float32 (9 significant digits)."""
    f = float(np.float32(v))
    if not np.isfinite(f):
        raise ArtifactError(f"a non-finite value {v!r} cannot be written as C")
    return f"{f:.8e}f"


def c_array(name: str, values: np.ndarray, per_line: int = 6) -> str:
    """``static const float name[...] = {...};`` of a 1-D or 2-D array, row-major (each row of
    a 2-D array in its own braces: the firmware builds with warnings as errors)."""
    a = np.asarray(values, dtype=np.float32)
    dims = "".join(f"[{d}]" for d in a.shape)

    def block(row: np.ndarray, indent: str) -> str:
        flat = [c_float(x) for x in row]
        lines = [", ".join(flat[i:i + per_line]) for i in range(0, len(flat), per_line)]
        return f"{indent}{{\n{indent}    " + f",\n{indent}    ".join(lines) + f"\n{indent}}}"

    if a.ndim == 1:
        return f"static const float {name}{dims} = {block(a, '')};\n"
    if a.ndim != 2:
        raise ArtifactError(f"{name}: only 1-D and 2-D arrays are written, got shape {a.shape}")
    rows = ",\n".join(block(r, "    ") for r in a)
    return f"static const float {name}{dims} = {{\n{rows}\n}};\n"


@dataclass(frozen=True)
class PolicyC:
    """The generated sources."""

    header: str
    source: str


def _check(policy: LowLevelPolicy) -> None:
    if policy.approach not in APPROACHES:
        raise ArtifactError(f"a {policy.approach} policy has no onboard mapping")
    net = policy.net
    if net.output != "tanh" or net.out_dim != 4 or net.in_dim != policy.env.obs_dim:
        raise ArtifactError("an onboard policy needs a tanh MLP from the observation to 4 actions")


def _header(policy: LowLevelPolicy) -> str:
    env, net = policy.env, policy.net
    widest = max(int(w.shape[0]) for w in net.weights)
    mapping = ("void cfrl_policy_motor_pwm(const float action[4], float hover_pwm, float pwm[4]);"
               if policy.approach == "pure-rl" else
               "void cfrl_policy_rate_command(const float action[4], float hover_pwm, float *thrust_pwm,\n"
               "                              float rates_dps[3]);")
    return f"""/* cfrl policy {policy.name} ({policy.version_id}), approach {policy.approach}.
 * Written by cfrl from the stored version; plain C, no firmware headers. SI units. */
#ifndef CFRL_POLICY_H
#define CFRL_POLICY_H

#define CFRL_POLICY_OBS_DIM {env.obs_dim}
#define CFRL_POLICY_ACT_DIM 4
#define CFRL_POLICY_HISTORY {env.history}
#define CFRL_POLICY_WIDEST {widest}
#define CFRL_POLICY_CONTROL_HZ {int(round(env.control_hz))}
#define CFRL_POLICY_APPROACH_{policy.approach.replace("-", "_").upper()} 1

extern const char cfrl_policy_version[];
extern const char cfrl_policy_name[];
extern const float cfrl_policy_hover_pwm;
extern const float cfrl_policy_target[3];

/* The actor's input from position (m), target (m), quaternion x y z w (body to world),
 * velocity (m/s), body rate (rad/s) and the action history (newest first, H x 4). */
void cfrl_policy_observe(const float pos[3], const float target[3], const float quat[4],
                         const float vel[3], const float omega[3],
                         const float history[CFRL_POLICY_HISTORY * 4],
                         float obs[CFRL_POLICY_OBS_DIM]);
/* The deterministic action in [-1, 1]. */
void cfrl_policy_act(const float *obs, float *action);
/* Shift the history one place and put the action first. */
void cfrl_policy_push_history(float history[CFRL_POLICY_HISTORY * 4], const float action[4]);
{mapping}

#endif
"""


def _forward(policy: LowLevelPolicy) -> str:
    net = policy.net
    last = len(net.weights) - 1
    act = "cfrl_relu" if net.hidden == "relu" else "tanhf"
    out = []
    for i, w in enumerate(net.weights):
        n_out, n_in = int(w.shape[0]), int(w.shape[1])
        src = "obs" if i == 0 else f"h{(i - 1) % 2}"
        dst = "out" if i == last else f"h{i % 2}"
        fn = "tanhf" if i == last else act
        out.append(f"    for (int j = 0; j < {n_out}; j++) {{\n"
                   f"        float acc = 0.0f;\n"
                   f"        for (int k = 0; k < {n_in}; k++) {{\n"
                   f"            acc += W{i}[j][k] * {src}[k];\n"
                   f"        }}\n"
                   f"        {dst}[j] = {fn}(acc + B{i}[j]);\n"
                   f"    }}\n")
    return "".join(out)


def _mapping(policy: LowLevelPolicy) -> str:
    env = policy.env
    if policy.approach == "pure-rl":
        return f"""
void cfrl_policy_motor_pwm(const float action[4], float hover_pwm, float pwm[4])
{{
    for (int i = 0; i < 4; i++) {{
        pwm[i] = cfrl_clip(hover_pwm * (1.0f + {c_float(env.pwm_span)} * action[i]), 0.0f,
                           {c_float(PWM_MAX)});
    }}
}}
"""
    rates = ", ".join(c_float(r) for r in env.max_rate_dps)
    return f"""
static const float MAX_RATE_DPS[3] = {{{rates}}};

void cfrl_policy_rate_command(const float action[4], float hover_pwm, float *thrust_pwm,
                              float rates_dps[3])
{{
    /* a positive a0 may span less than a negative one (the env's thrust headroom) */
    const float span = action[0] > 0.0f ? {c_float(env.up_span())} : {c_float(env.thrust_span)};
    *thrust_pwm = cfrl_clip(hover_pwm * (1.0f + span * action[0]), {c_float(MANUAL_THRUST_MIN)},
                            {c_float(MANUAL_THRUST_MAX)});
    for (int i = 0; i < 3; i++) {{
        rates_dps[i] = action[i + 1] * MAX_RATE_DPS[i];
    }}
}}
"""


def policy_c(policy: LowLevelPolicy) -> PolicyC:
    """``policy.h`` and ``policy.c`` of a low-level policy."""
    _check(policy)
    env, net = policy.env, policy.net
    arrays = "".join(c_array(f"W{i}", w) + c_array(f"B{i}", b)
                     for i, (w, b) in enumerate(zip(net.weights, net.biases, strict=True)))
    target = ", ".join(c_float(t) for t in env.target)
    source = f"""/* cfrl policy {policy.name}: {policy.version_id}
 * approach {policy.approach}, {net.in_dim} inputs, hidden {[int(w.shape[0]) for w in net.weights[:-1]]}
 * ({net.hidden}), 4 tanh outputs, {env.control_hz:g} Hz. Written by cfrl; do not edit. */
#include <math.h>
#include "policy.h"

const char cfrl_policy_version[] = "{policy.version_id}";
const char cfrl_policy_name[] = "{policy.name}";
const float cfrl_policy_hover_pwm = {c_float(policy.hover_pwm)};
const float cfrl_policy_target[3] = {{{target}}};

{arrays}
static float cfrl_relu(float x) {{ return x > 0.0f ? x : 0.0f; }}

static float cfrl_clip(float x, float lo, float hi) {{ return x < lo ? lo : (x > hi ? hi : x); }}

void cfrl_policy_observe(const float pos[3], const float target[3], const float quat[4],
                         const float vel[3], const float omega[3],
                         const float history[CFRL_POLICY_HISTORY * 4],
                         float obs[CFRL_POLICY_OBS_DIM])
{{
    const float qx = quat[0], qy = quat[1], qz = quat[2], qw = quat[3];
    float e[3];
    for (int i = 0; i < 3; i++) {{
        e[i] = pos[i] - target[i];
    }}
    /* the error scaled down to at most pos_clip_m long (clip_norm) */
    const float norm = sqrtf(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    const float scale = fminf(1.0f, {c_float(env.pos_clip_m)} / fmaxf(norm, 1e-12f));
    for (int i = 0; i < 3; i++) {{
        obs[i] = e[i] * scale;
    }}
    /* body-to-world rotation matrix, row-major (cfrl.geometry.rotation_matrices) */
    obs[3] = 1.0f - 2.0f * (qy * qy + qz * qz);
    obs[4] = 2.0f * (qx * qy - qw * qz);
    obs[5] = 2.0f * (qx * qz + qw * qy);
    obs[6] = 2.0f * (qx * qy + qw * qz);
    obs[7] = 1.0f - 2.0f * (qx * qx + qz * qz);
    obs[8] = 2.0f * (qy * qz - qw * qx);
    obs[9] = 2.0f * (qx * qz - qw * qy);
    obs[10] = 2.0f * (qy * qz + qw * qx);
    obs[11] = 1.0f - 2.0f * (qx * qx + qy * qy);
    for (int i = 0; i < 3; i++) {{
        obs[12 + i] = vel[i] / {c_float(env.vel_scale)};
        obs[15 + i] = omega[i] / {c_float(env.rate_scale)};
    }}
    for (int i = 0; i < CFRL_POLICY_HISTORY * 4; i++) {{
        obs[18 + i] = history[i];
    }}
}}

void cfrl_policy_act(const float *obs, float *action)
{{
    /* fixed-size stack buffers: no allocation in the stabilizer loop */
    float h0[CFRL_POLICY_WIDEST];
    float h1[CFRL_POLICY_WIDEST];
    float out[4];
    (void)h1;
{_forward(policy)}    for (int i = 0; i < 4; i++) {{
        action[i] = cfrl_clip(out[i], -1.0f, 1.0f);
    }}
}}

void cfrl_policy_push_history(float history[CFRL_POLICY_HISTORY * 4], const float action[4])
{{
    for (int i = CFRL_POLICY_HISTORY * 4 - 1; i >= 4; i--) {{
        history[i] = history[i - 4];
    }}
    for (int i = 0; i < 4; i++) {{
        history[i] = action[i];
    }}
}}
{_mapping(policy)}"""
    return PolicyC(header=_header(policy), source=source)
