"""A low-level hover policy as plain weights: what a flight loop needs to run it.

A version's manifest carries ``policy.format`` = ``cfrl-lowlevel-v1``, the approach, the env
config (observation scales, history length, action mapping) and the hover PWM the actions
are scaled about; the weights are an :class:`~cfrl.rl.common.policy.Mlp` in safetensors (the same
layout as the position-delta policies).  Nothing is unpickled.

Per control period the flight loop builds the observation from the drone's 12-D state
estimate (:meth:`LowLevelPolicy.observation`, the same function training used), asks for an
action (:meth:`LowLevelPolicy.act`, which also appends it to the action history) and sends
either four motor PWMs (:meth:`motor_pwm`) or a thrust and body rates (:meth:`rate_command`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.control.power import PWM_MAX
from cfrl.errors import ArtifactError
from cfrl.geometry import quat_from_rpy, rotation_matrices
from cfrl.rl.common.policy import WEIGHTS_FILE, Mlp, read_stored_policy
from cfrl.rl.common.registry import Version, resolve
from cfrl.rl.hover.lowlevel_config import LOWLEVEL_FORMAT, LowLevelEnvConfig
from cfrl.rl.hover.lowlevel_env import MANUAL_THRUST_MAX, MANUAL_THRUST_MIN, actor_observation


def is_lowlevel(manifest: dict[str, Any]) -> bool:
    """Whether a hover version's manifest describes a low-level policy."""
    pol = manifest.get("policy")
    return isinstance(pol, dict) and pol.get("format") == LOWLEVEL_FORMAT


@dataclass
class LowLevelPolicy:
    """A loaded low-level policy; keeps the action history of the flight it is flying."""

    name: str
    path: Path | None
    env: LowLevelEnvConfig
    net: Mlp
    hover_pwm: float
    """PWM counts about which the actions are scaled."""
    weights_sha256: str
    manifest: dict[str, Any]
    version_id: str = ""
    """The registry's content id of the version (``sha256:…``)."""
    hover_from_takeoff: bool = False
    """Centre the actions on the drone's own hover command, measured after a take-off
    (:func:`cfrl.flight.lowlevel_loop.measure_hover_command`), instead of ``hover_pwm`` (the
    airframe's it was trained on): a heavier drone or a sagging battery then stays balanced.
    Versions made before it fly ``hover_pwm`` from the floor, as they were verified."""
    history: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.reset()

    @property
    def approach(self) -> str:
        return self.env.approach

    @property
    def control_hz(self) -> float:
        return self.env.control_hz

    @property
    def target(self) -> np.ndarray:
        return np.asarray(self.env.target, dtype=float)

    def reset(self) -> None:
        """A fresh action history (a new flight)."""
        self.history = np.zeros((1, self.env.history, 4))

    def observation(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """The actor's input (1, obs_dim) for the state ``[x y z roll pitch yaw vx vy vz wx wy
        wz]`` (m, rad ZYX standard signs, m/s, body rad/s).  Flying to another ``target``
        (m) shifts the position so the policy sees its own target."""
        x = np.asarray(state12, dtype=float)
        if x.shape != (12,):
            raise ArtifactError(f"a low-level policy takes a 12-D state, got shape {x.shape}")
        pos = x[None, :3].copy()
        if target is not None:
            pos += self.target - np.asarray(target, dtype=float)
        rot = rotation_matrices(quat_from_rpy(x[None, 3:6]))
        return actor_observation(self.env, pos, rot, x[None, 6:9], x[None, 9:12], self.history,
                                 self.target)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions (N, 4) in [−1, 1] (no history kept: for evaluations)."""
        return np.clip(self.net(obs), -1.0, 1.0)

    def act(self, state12: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """The action (4,) for one state; appended to the history."""
        a = self.act_batch(self.observation(state12, target))
        self.history = np.roll(self.history, 1, axis=1)
        self.history[:, 0] = a
        return a[0]

    def motor_pwm(self, a: np.ndarray) -> np.ndarray:
        """pure-rl: motor commands m1..m4 (PWM counts) of an action."""
        if self.approach != "pure-rl":
            raise ArtifactError(f"a {self.approach} policy commands thrust and rates, not motors")
        return np.clip(self.hover_pwm * (1.0 + self.env.pwm_span * np.asarray(a, dtype=float)), 0.0, PWM_MAX)

    def rate_command(self, a: np.ndarray) -> tuple[float, np.ndarray]:
        """rates: (collective thrust PWM, body rates deg/s (roll, pitch standard sign, yaw))."""
        if self.approach != "rates":
            raise ArtifactError(f"a {self.approach} policy commands motors, not rates")
        a = np.asarray(a, dtype=float)
        span = self.env.up_span() if a[0] > 0.0 else self.env.thrust_span
        thrust = float(np.clip(self.hover_pwm * (1.0 + span * a[0]),
                               MANUAL_THRUST_MIN, MANUAL_THRUST_MAX))
        return thrust, a[1:4] * np.asarray(self.env.max_rate_dps)


HOVER_FROM_TAKEOFF = "takeoff"
"""The manifest's ``hover_pwm_from`` for a policy centred on the hover command measured in flight."""


def lowlevel_manifest(env: LowLevelEnvConfig, net: Mlp, hover_pwm: float,
                      hover_from_takeoff: bool = False) -> dict[str, Any]:
    """The ``policy`` section of a low-level version's manifest."""
    out = {"file": WEIGHTS_FILE, "format": LOWLEVEL_FORMAT, "output": net.output,
           "hidden_activation": net.hidden, "approach": env.approach, "obs_dim": env.obs_dim,
           "action_dim": 4, "control_hz": env.control_hz, "target": list(env.target),
           "hover_pwm": hover_pwm, "hidden": [int(w.shape[0]) for w in net.weights[:-1]]}
    if hover_from_takeoff:
        out["hover_pwm_from"] = HOVER_FROM_TAKEOFF
    return out


def policy_from_version(v: Version) -> LowLevelPolicy:
    """A low-level policy from a verified registry version; see
    :func:`~cfrl.rl.common.policy.read_stored_policy` for what is checked."""
    s = read_stored_policy(v, LOWLEVEL_FORMAT, LowLevelEnvConfig.from_dict,
                           lambda env: (env.obs_dim, 4, "tanh"), env_what="low-level env config")
    return LowLevelPolicy(name=v.name, path=v.path, env=s.env, net=s.net,
                          hover_pwm=float(s.section["hover_pwm"]), weights_sha256=s.weights_sha256,
                          manifest=v.manifest, version_id=v.id,
                          hover_from_takeoff=s.section.get("hover_pwm_from") == HOVER_FROM_TAKEOFF)


def load_lowlevel_policy(spec: str | Path, root: Path | None = None) -> LowLevelPolicy:
    """A verified low-level policy from ``vN``, ``latest`` or a version folder."""
    return policy_from_version(resolve("hover", str(spec), root))
