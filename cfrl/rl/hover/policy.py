"""Hover policies (position deltas or motor commands, format ``cfrl-mlp-v1``) as plain weights.

A version's manifest says everything a flight loop needs besides the weights: the approach,
the target the policy was trained for, the action scale, the control rate, the observation
layout.  :func:`load_policy` resolves ``vN``, ``latest``, an id or a folder through the
registry, which checks every file's sha256, that nothing unlisted or linked is in the folder
and that the manifest is the one the version id was computed over, first;
:func:`load_any_policy` loads either kind of hover version (this one or a low-level one).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.errors import ArtifactError
from cfrl.rl.common.policy import FORMAT, WEIGHTS_FILE, Mlp, read_stored_policy
from cfrl.rl.common.registry import Version, resolve
from cfrl.rl.hover.batch import OBS_LIMIT, action_dim, climb_first
from cfrl.rl.hover.config import OBSERVATION_LAYOUT, PRIMITIVES, HoverEnvConfig
from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy, is_lowlevel
from cfrl.rl.hover.lowlevel_policy import policy_from_version as lowlevel_policy_from_version


@dataclass(frozen=True)
class HoverPolicy:
    """A loaded hover policy and the facts a flight loop needs to run it.

    The flight loop reads the 12-D state (``observation_layout``; m, rad, m/s, rad/s) at
    ``control_hz`` and, per approach: ``closed-loop``/``discrete`` send the position setpoint
    :meth:`setpoint` and hold it until the drone is within ``reach_tol_m`` of it or
    ``step_timeout_s`` has passed; ``open-loop`` sends a new :meth:`setpoint` every period;
    ``pure-rl`` sends :meth:`motor_pwm` every period.
    """

    name: str
    path: Path | None
    env: HoverEnvConfig
    net: Mlp
    hover_pwm: float
    """pure-rl: the PWM about which the actions are scaled (counts)."""
    weights_sha256: str
    manifest: dict[str, Any]
    version_id: str = ""
    """The registry's content id of the version (``sha256:…``; empty for an unsaved policy)."""

    @property
    def approach(self) -> str:
        return self.env.approach

    @property
    def target(self) -> np.ndarray:
        """The hover point it was trained for, m."""
        return np.asarray(self.env.target, dtype=float)

    @property
    def action_scale(self) -> float:
        return self.env.action_scale

    @property
    def control_hz(self) -> float:
        return self.env.control_hz

    @property
    def reach_tol_m(self) -> float:
        return self.env.reach_tol_m

    @property
    def step_timeout_s(self) -> float:
        return self.env.step_timeout_s

    @property
    def observation_layout(self) -> tuple[str, ...]:
        return OBSERVATION_LAYOUT

    def observation(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """The network's input for a state (…, 12).  Flying to another ``target`` (m) shifts
        the position so the policy sees its own target (free space is translation-invariant
        away from the floor)."""
        obs = np.array(state12, dtype=np.float64)
        if obs.shape[-1] != 12:
            raise ArtifactError(f"a hover policy takes a 12-D state, got shape {obs.shape}")
        if target is not None:
            obs[..., :3] += self.target - np.asarray(target, dtype=float)
        return np.clip(obs, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions for observations (N, 12): (N, k) in [-1, 1], or (N,) primitive
        indices for the discrete approach."""
        out = self.net(obs)
        if self.approach == "discrete":
            return np.argmax(out, axis=-1)
        return np.clip(out, -1.0, 1.0)

    def act(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """The action for one 12-D state (see :meth:`act_batch`)."""
        return self.act_batch(self.observation(state12, target)[None])[0]

    def delta(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """Commanded displacement Δ (3,), m, for the controller-based approaches."""
        if self.approach == "pure-rl":
            raise ArtifactError("a pure-rl policy commands motors, not a displacement")
        a = self.act(state12, target)
        if self.approach == "discrete":
            d = np.asarray(PRIMITIVES[int(a)], dtype=float) * self.action_scale
        else:
            d = np.asarray(a, dtype=float) * self.action_scale
        # on the floor a version trained with climb_below_m climbs straight up, as in training
        z = np.array([float(state12[2])])
        return climb_first(d[None], z, self.env.climb_below_m)[0]

    def setpoint(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """Position setpoint pos + Δ (3,), m, world frame; for closed-loop and discrete raised
        to at least ``min_setpoint_z_m``, exactly as in training."""
        sp = np.asarray(state12[:3], dtype=float) + self.delta(state12, target)
        if self.approach in ("closed-loop", "discrete"):
            sp[2] = max(sp[2], self.env.min_setpoint_z_m)
        return sp

    def motor_pwm(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """pure-rl: motor commands m1..m4, PWM counts."""
        if self.approach != "pure-rl":
            raise ArtifactError(f"a {self.approach} policy commands setpoints, not motors")
        a = np.asarray(self.act(state12, target), dtype=float)
        return np.clip(self.hover_pwm * (1.0 + self.env.pwm_span * a), 0.0, 65535.0)


def policy_manifest(env: HoverEnvConfig, net: Mlp, hover_pwm: float) -> dict[str, Any]:
    """The ``policy`` section of a version's manifest."""
    return {"file": WEIGHTS_FILE, "format": FORMAT, "output": net.output, "hidden_activation": net.hidden,
            "approach": env.approach, "observation_layout": list(OBSERVATION_LAYOUT),
            "action_dim": net.out_dim, "action_scale": env.action_scale,
            "control_hz": env.control_hz, "target": list(env.target),
            "reach_tol_m": env.reach_tol_m, "step_timeout_s": env.step_timeout_s,
            "hover_pwm": hover_pwm, "pwm_span": env.pwm_span,
            "hidden": [int(w.shape[0]) for w in net.weights[:-1]]}


def _hover_fits(env: HoverEnvConfig) -> tuple[int, int, str]:
    if env.approach == "discrete":
        return 12, len(PRIMITIVES), "linear"
    return 12, action_dim(env.approach), "tanh"


def policy_from_version(v: Version) -> HoverPolicy:
    """A hover policy (position deltas or motors, format ``cfrl-mlp-v1``) from a verified
    registry version; see :func:`read_stored_policy` for what is checked."""
    s = read_stored_policy(v, FORMAT, HoverEnvConfig.from_dict, _hover_fits)
    return HoverPolicy(name=v.name, path=v.path, env=s.env, net=s.net,
                       hover_pwm=float(s.section.get("hover_pwm", 0.0)),
                       weights_sha256=s.weights_sha256, manifest=v.manifest, version_id=v.id)


def load_policy(spec: str | Path, root: Path | None = None) -> HoverPolicy:
    """A verified hover policy from ``vN``, ``latest``, an id or a version folder.

    Raises :class:`ArtifactError` if a file is missing or fails its sha256, if the weights
    are not listed in the manifest, or if they do not fit the approach.
    """
    return policy_from_version(resolve("hover", str(spec), root))


def load_any_policy(spec: str, root: Path | None = None) -> HoverPolicy | LowLevelPolicy:
    """A verified hover policy of any approach: :class:`LowLevelPolicy` or
    :class:`HoverPolicy`."""
    v = resolve("hover", spec, root)
    if is_lowlevel(v.manifest):
        return lowlevel_policy_from_version(v)
    return policy_from_version(v)


def default_steps(pol: Any) -> int:
    """A policy's own evaluation length: its preset's ``final_eval_steps`` (actions)."""
    fallback = 1500 if isinstance(pol, LowLevelPolicy) else 200
    return int(pol.manifest.get("config", {}).get("train", {}).get("final_eval_steps", fallback))


__all__ = ["WEIGHTS_FILE", "HoverPolicy", "default_steps", "load_any_policy", "load_policy",
           "policy_from_version", "policy_manifest"]
