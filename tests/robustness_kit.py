"""A hover policy written by hand for the robustness tests: a saturating proportional law.

Δ/0.05 m = tanh(gain · (target − pos)) per axis, built from ReLU units exactly as a trained
actor is (12 → 6 ReLU → 3 tanh) and stored as a complete, hashed version, so the tests run
the real loading, sweeping and flying code without a training run.  It flies to the target
and hovers there (a closed-loop step lasts until the Mellinger reaches pos + Δ), so wind
changes what it measures in the way the study needs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cfrl.rl.common.policy import WEIGHTS_FILE, Mlp
from cfrl.rl.common.registry import Version, write_version
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.policy import policy_manifest


def proportional_net(target: tuple[float, float, float], gain: float) -> Mlp:
    """relu(±(target − pos)) then gain · (positive − negative) part, tanh at the output."""
    w0 = np.zeros((6, 12), np.float32)
    b0 = np.zeros(6, np.float32)
    w1 = np.zeros((3, 6), np.float32)
    for i in range(3):
        w0[i, i], b0[i] = -1.0, target[i]
        w0[3 + i, i], b0[3 + i] = 1.0, -target[i]
        w1[i, i], w1[i, 3 + i] = gain, -gain
    return Mlp((w0, w1), (b0, np.zeros(3, np.float32)), "tanh")


def write_proportional_policy(root: Path, gain: float = 20.0, max_steps: int = 40,
                              step_timeout_s: float = 0.3, extra: dict | None = None) -> Version:
    """Write the next ``hover/vN`` under ``root`` with that policy (closed-loop, target [0, 0, 1])."""
    env = HoverEnvConfig(approach="closed-loop", max_steps=max_steps, step_timeout_s=step_timeout_s)
    net = proportional_net(env.target, gain)
    manifest = {"approach": env.approach, "config": {"env": env.to_dict(), "train": {"goal_tol_m": 0.05}},
                "policy": policy_manifest(env, net, hover_pwm=0.0), **(extra or {})}
    return write_version("hover", {WEIGHTS_FILE: net.to_bytes()}, manifest, root=root)
