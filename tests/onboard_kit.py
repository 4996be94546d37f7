"""Helpers of the onboard-export tests: compile the exported C on the host, call it through
ctypes, record observations from a policy's own rollouts, bound float32 rounding."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cfrl.rl.common.policy import Mlp
from cfrl.rl.hover.lowlevel_env import LowLevelBatch
from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy

REPO_POLICIES = Path(__file__).resolve().parents[1] / "policies"
CFLAGS = ["-O2", "-std=c11", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror"]
"""-ffp-contract=off: no fused multiply-add, so each product and sum rounds as written."""
F32 = ctypes.POINTER(ctypes.c_float)
U = 2.0 ** -24
"""float32 unit roundoff."""


def compiler() -> str | None:
    return shutil.which("gcc") or shutil.which("cc")


def compile_policy(app_dir: Path, out: Path) -> ctypes.CDLL:
    cc = compiler()
    assert cc is not None
    so = out / "libcfrl_policy.so"
    subprocess.run(["nice", "-n", "19", cc, *CFLAGS, "-shared", "-fPIC", "-o", str(so),
                    str(app_dir / "src" / "policy.c"), "-lm"], check=True, capture_output=True, text=True)
    lib = ctypes.CDLL(str(so))
    lib.cfrl_policy_act.argtypes = [F32, F32]
    lib.cfrl_policy_observe.argtypes = [F32] * 7
    lib.cfrl_policy_push_history.argtypes = [F32, F32]
    return lib


def ptr(a: np.ndarray) -> ctypes._Pointer:  # type: ignore[type-arg]
    assert a.dtype == np.float32 and a.flags["C_CONTIGUOUS"]
    return a.ctypes.data_as(F32)


def c_actions(lib: ctypes.CDLL, obs: np.ndarray) -> np.ndarray:
    obs = np.ascontiguousarray(obs, dtype=np.float32)
    out = np.zeros((obs.shape[0], 4), dtype=np.float32)
    for i in range(obs.shape[0]):
        lib.cfrl_policy_act(ptr(obs[i]), ptr(out[i]))
    return out


@dataclass
class Recorded:
    """Observations (N, obs_dim) float32 and the raw inputs they were built from."""

    obs: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    history: np.ndarray


def record_rollouts(policy: LowLevelPolicy, n: int = 64, steps: int = 160, seed: int = 7) -> Recorded:
    """The policy flying its own training env (randomised drones, the env's start draws, new
    episodes where one ends): every observation it saw, n·steps of them."""
    batch = LowLevelBatch(policy.env, n=n, seed=seed, randomise=True)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "pos", "quat", "vel", "omega", "history")}
    obs = batch.observe()
    for _ in range(steps):
        s = batch.phys.state()
        rec["obs"].append(obs)
        rec["pos"].append(s.pos.copy())
        rec["quat"].append(s.quat.copy())
        rec["vel"].append(s.vel.copy())
        rec["omega"].append(s.omega.copy())
        rec["history"].append(batch.history.copy())
        obs, _, term, trunc, _ = batch.step(policy.act_batch(obs))
        done = term | trunc
        if done.any():
            batch.reset(done)
            obs = batch.observe()
    return Recorded(**{k: np.concatenate(v) for k, v in rec.items()})


def forward_error_bound(net: Mlp, obs: np.ndarray) -> np.ndarray:
    """A bound (N, 4) on |float32 C forward − exact forward| for these inputs.

    Per layer a float32 dot product of n terms plus the bias is within γ = (n+1)u/(1−(n+1)u)
    of Σ|w||h| + |b| (Higham, recursive summation); an input already off by δ moves the sum
    by at most |W|δ (the activations are 1-Lipschitz); tanhf adds at most 2 ulp."""
    h = np.asarray(obs, dtype=np.float64)
    delta = np.zeros_like(h)
    last = len(net.weights) - 1
    for i, (w, b) in enumerate(zip(net.weights, net.biases, strict=True)):
        w64, b64 = np.asarray(w, np.float64), np.asarray(b, np.float64)
        n1 = w64.shape[1] + 1
        gamma = n1 * U / (1 - n1 * U)
        z = h @ w64.T + b64
        delta = delta @ np.abs(w64).T + gamma * ((np.abs(h) + delta) @ np.abs(w64).T + np.abs(b64))
        if i < last:
            h = np.maximum(z, 0.0) if net.hidden == "relu" else np.tanh(z)
            delta = delta + (0.0 if net.hidden == "relu" else 4 * U * np.abs(h))
        else:
            h = np.tanh(z)
            delta = delta + 4 * U * np.abs(h)
    return delta
