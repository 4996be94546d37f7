"""Configurations of the low-level hover task and of its torch TD3 learner.

The task (:class:`LowLevelEnvConfig`) says how an action is executed, what the actor and
critic observe, the reward and its curriculum, the domain randomisation and how episodes
start; the learner (:class:`LowLevelTrainConfig`) is TD3's settings and the training loop.
SI units: metres, seconds, newtons, radians (rates the firmware takes in deg/s say so).

What makes motor-level learning fast (facts from "Learning to Fly in Seconds", Eschmann et
al., 2023, and what we measured here), and where each lives:

- the actor sees its own recent actions (``history``): with a motor lag the last commands are
  part of the state, and the policy cannot infer them from one observation;
- the attitude as a rotation matrix (no angle wrap, no gimbal singularity);
- a curriculum on the reward's regularising terms (velocity, body rate, action magnitude and
  change): weak at first so the agent learns to reach the target, full later so it holds it
  still (``curriculum_start``, ``curriculum_steps``);
- many episodes stepped together on the batched physics and a cheap off-policy update
  (:mod:`cfrl.rl.hover.td3_torch`);
- an asymmetric critic: it also sees the randomised parameters and the motors' lagged state,
  which the actor cannot observe (it only trains the actor, so it never flies);
- a positive per-step reward (``alive``) so ending an episode early is never attractive;
- domain randomisation of weight, thrust map and motor lag, a first-order motor model;
- observations normalised by fixed scales, the position error clipped to ``pos_clip_m`` so far
  starts look like the edge of the training region;
- (ours, issue 30) a mirror-symmetry loss on the actor (:mod:`cfrl.rl.hover.lowlevel_symmetry`):
  the airframe is symmetric about both body planes, a symmetric policy cannot settle to one
  side of the target, and the learner need not learn each side separately.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from cfrl.errors import ConfigError
from cfrl.rl.hover.config import config_kwargs

LOWLEVEL_APPROACHES: tuple[str, ...] = ("pure-rl", "rates")
"""``pure-rl``: four motor commands; ``rates``: collective thrust and body rates executed by
the firmware's PID attitude-rate loop."""

LOWLEVEL_FORMAT = "cfrl-lowlevel-v1"
"""The manifest ``policy.format`` of a low-level version."""


@dataclass(frozen=True)
class RewardWeights:
    """Per-step reward r = alive − (pos·‖e‖ + att·(1 − R₃₃) + c·(vel·‖v‖² + rate·‖ω‖²
    + act·‖a‖² + dact·‖a − a_prev‖²)), with e the clipped position error (m), R₃₃ the cosine
    of the tilt, v m/s, ω rad/s, a the action in [−1, 1] and c the curriculum factor."""

    alive: float = 2.0
    pos: float = 1.0
    att: float = 0.2
    vel: float = 0.05
    rate: float = 0.005
    act: float = 0.02
    dact: float = 0.1
    crash: float = 10.0
    """Subtracted on a crash (the episode ends there)."""


@dataclass(frozen=True)
class LowLevelEnvConfig:
    """The low-level hover task."""

    approach: str = "pure-rl"
    target: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Hover point, m (world)."""
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The report's start (resting on the floor at the origin), m."""
    start_low: tuple[float, float, float] = (-1.0, -1.0, 0.0)
    start_high: tuple[float, float, float] = (1.0, 1.0, 2.0)
    """Training start box, m; z at or below the floor means resting on the floor."""
    start_prob: float = 0.1
    """Chance an episode starts exactly at ``start``."""
    floor_prob: float = 0.25
    """Chance a box start is put on the floor (motors off) instead of in the air."""
    init_tilt_rad: float = 0.2
    init_speed_mps: float = 0.3
    init_rate_rps: float = 0.5
    """Air starts: tilt, speed and body rate drawn uniformly up to these, rad, m/s, rad/s."""
    control_hz: float = 100.0
    """Rate of the policy, Hz: the rate at which the drone's state estimate is logged and a
    setpoint streamed over cflib (10 ms log period)."""
    history: int = 8
    """Past actions the actor sees (80 ms at 100 Hz: longer than the motor lag)."""
    pwm_span: float = 0.6
    """pure-rl: motor PWM = hover PWM · (1 + pwm_span · a)."""
    thrust_span: float = 0.6
    """rates: collective thrust PWM = hover PWM · (1 + thrust_span · a₀), kept inside what
    cflib's manual setpoint carries (10001–60000)."""
    thrust_headroom: float | None = None
    """rates: with it, a positive a₀ spans at most this fraction above hover (the headroom
    the command ceiling leaves the airframe: 6 % on the calibrated CF2.1, where the symmetric
    span would saturate 90 % of the upper half of the action range); None: symmetric."""
    max_rate_dps: tuple[float, float, float] = (200.0, 200.0, 90.0)
    """rates: body-rate command = a₁₋₃ · this, deg/s (roll, pitch standard sign, yaw)."""
    pos_clip_m: float = 1.0
    vel_scale: float = 2.0
    rate_scale: float = 10.0
    """Observation scales: position error clipped to this norm (m), velocity / vel_scale,
    body rate / rate_scale."""
    max_steps: int = 300
    """Actions per training episode (3 s)."""
    bound_m: float = 6.0
    max_tilt_rad: float = 1.4
    """A crash: farther than bound_m from the target, or tilted more than this."""
    mass_frac: float = 0.05
    thrust_frac: float = 0.05
    motor_tau_max_s: float = 0.04
    """Domain randomisation per episode: weight ±mass_frac (an extra vertical force; the
    inertia is the model's), thrust map (PWM→RPM gain) ±thrust_frac, first-order motor time
    constant uniform in [0, motor_tau_max_s]."""
    reward: RewardWeights = RewardWeights()

    @property
    def period_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def act_dim(self) -> int:
        return 4

    @property
    def obs_dim(self) -> int:
        """Actor input: clipped error 3, rotation matrix 9, velocity 3, body rate 3, history."""
        return 18 + 4 * self.history

    @property
    def privileged_dim(self) -> int:
        """Critic-only input: 3 randomised parameters and 4 lagged motor commands."""
        return 7

    def __post_init__(self) -> None:
        """Check every field on construction (ConfigError naming it)."""
        if self.approach not in LOWLEVEL_APPROACHES:
            raise ConfigError(f"unknown low-level approach {self.approach!r}")
        ratio = 500.0 / self.control_hz if self.control_hz > 0 else 0.0
        if not 1.0 <= self.control_hz <= 500.0 or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError("control_hz must divide the 500 Hz physics rate (e.g. 50, 100, 250)")
        for name in ("target", "start", "start_low", "start_high"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(c) for c in v):
                raise ConfigError(f"{name} must be three finite numbers (m)")
        if any(lo > hi for lo, hi in zip(self.start_low, self.start_high, strict=True)):
            raise ConfigError("start_low must not exceed start_high")
        if not (0 <= self.start_prob <= 1 and 0 <= self.floor_prob <= 1):
            raise ConfigError("start_prob and floor_prob must lie in [0, 1]")
        if self.history < 1 or self.max_steps < 1:
            raise ConfigError("history and max_steps must be positive")
        for name in ("pwm_span", "thrust_span", "pos_clip_m", "vel_scale", "rate_scale", "bound_m",
                     "max_tilt_rad"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive")
        if not (0 <= self.mass_frac < 0.5 and 0 <= self.thrust_frac < 0.5
                and 0 <= self.motor_tau_max_s < 0.5):
            raise ConfigError("randomisation ranges: mass_frac, thrust_frac < 0.5, motor_tau_max_s < 0.5 s")

    def replace(self, **changes: Any) -> LowLevelEnvConfig:
        """A copy with some fields changed (validated on construction)."""
        return dataclasses.replace(self, **changes)

    def up_span(self) -> float:
        """rates: the span of a positive a₀ (see ``thrust_headroom``)."""
        if self.thrust_headroom is None:
            return self.thrust_span
        return min(self.thrust_span, self.thrust_headroom)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if d["thrust_headroom"] is None:  # written only when set: older manifests read back the same
            del d["thrust_headroom"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LowLevelEnvConfig:
        kw = config_kwargs(cls, d, "low-level env",
                           ("target", "start", "start_low", "start_high", "max_rate_dps"))
        if "reward" in kw:
            kw["reward"] = RewardWeights(**kw["reward"])
        return cls(**kw)


@dataclass(frozen=True)
class LowLevelTrainConfig:
    """TD3 in torch on a batch of low-level episodes."""

    name: str = "fast"
    algo: str = "ppo"
    """``ppo`` (:mod:`cfrl.rl.hover.ppo_torch`, the preset) or ``td3``
    (:mod:`cfrl.rl.hover.td3_torch`, the off-policy learner of the paper, for comparison)."""
    n_envs: int = 256
    """Episodes stepped together."""
    timesteps: int = 2_000_000
    """Transitions to collect at most."""
    max_wall_s: float = 280.0
    """Stop after this much wall time, s (the issue's budget is 300 s)."""
    hidden: tuple[int, ...] = (64, 64)
    actor_lr: float = 5e-4
    critic_lr: float = 1e-3
    gamma: float = 0.99
    tau: float = 0.005
    batch_size: int = 512
    buffer_size: int = 300_000
    learning_starts: int = 25_600
    gradient_steps: int = 1
    """Gradient steps per batched env step (n_envs transitions)."""
    policy_delay: int = 2
    noise_std: float = 0.1
    final_noise_std: float = 0.03
    """Exploration noise (standard deviation on the action): TD3 lowers it linearly over the
    curriculum; PPO starts there, learns it and keeps it above the floor."""
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    curriculum_start: float = 0.1
    curriculum_steps: int = 393_216
    """The curriculum factor c rises linearly from curriculum_start to 1 over this many
    transitions (counted, not timed, so a loaded host trains the same schedule)."""
    start_scale_start: float = 0.3
    """Box starts begin this close to the target (a share of the box) and spread to the whole
    box over the same curriculum."""
    eval_every: int = 65_536
    """Transitions between evaluations (131 072 until issue 30: with the stop rule at the first
    evaluation within goal_tol_m, a finer cadence stops sooner)."""
    eval_steps: int = 400
    """Actions per evaluation episode (4 s)."""
    eval_random_starts: int = 4
    """Evaluation starts besides ``start``: seeded draws from the training start box."""
    goal_tol_m: float = 0.05
    stop_tol_m: float = 0.05
    """The stop rule's bar, m (at most goal_tol_m).  A bar under goal_tol_m needs the periodic
    evaluations' arrival radius tightened with it: an evaluation episode ends after 1 s inside
    goal_tol_m, so its final distances sit just under goal_tol_m (measured: with a 4 cm bar
    rates never stopped within 280 s, seeds 0 and 1; learning_speed_stop4cm.json).  With the
    5 cm bar, pure-rl seed 2 stopped on a policy that ended 5.03 cm off in its 15 s
    evaluation (learning_speed.json)."""
    patience: int = 1
    """Stop once every evaluation episode ends within stop_tol_m in this many evaluations in
    a row (and the curriculum is complete).  1 since issue 30 (2 before): the version's own
    15 s evaluation, from the held-out starts too, judges the result, not the stop rule."""
    final_eval_steps: int = 1_500
    """Actions per episode of the evaluation written into the version (15 s: enough to fly
    in from 3.5 m)."""
    torch_threads: int = 1
    rollout_steps: int = 16
    """PPO: actions per episode slot between updates (n_envs · rollout_steps transitions)."""
    gae_lambda: float = 0.95
    clip: float = 0.2
    epochs: int = 10
    minibatches: int = 4
    symmetry_weight: float = 1.0
    """PPO: weight of the mirror-symmetry loss on the actor (:mod:`cfrl.rl.hover.lowlevel_symmetry`:
    the squared difference between the action at a mirrored observation and the mirrored
    action, over both mirrors); 0: none (the preset before issue 30)."""

    def __post_init__(self) -> None:
        """Check every field on construction (ConfigError naming it)."""
        if self.algo not in ("ppo", "td3"):
            raise ConfigError(f"unknown low-level algorithm {self.algo!r}; choose ppo or td3")
        ints = ("rollout_steps", "epochs", "minibatches", "n_envs", "timesteps", "batch_size",
                "buffer_size", "gradient_steps", "policy_delay",
                "eval_every", "eval_steps", "patience", "final_eval_steps", "torch_threads")
        for name in ints:
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be positive")
        if self.max_wall_s <= 0 or not 0 < self.gamma <= 1 or not 0 < self.tau <= 1:
            raise ConfigError("max_wall_s > 0, gamma and tau in (0, 1] required")
        if not self.hidden or any(w < 1 for w in self.hidden):
            raise ConfigError("hidden needs at least one positive layer width")
        if not self.symmetry_weight >= 0:
            raise ConfigError("symmetry_weight must be >= 0")
        if not 0 < self.stop_tol_m <= self.goal_tol_m:
            raise ConfigError("stop_tol_m must be positive and at most goal_tol_m")
        if not 0 <= self.curriculum_start <= 1 or self.curriculum_steps < 1:
            raise ConfigError("curriculum_start in [0, 1] and curriculum_steps >= 1 required")

    def replace(self, **changes: Any) -> LowLevelTrainConfig:
        """A copy with some fields changed (validated on construction)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def lowlevel_preset(approach: str, timesteps: int | None = None
                    ) -> tuple[LowLevelEnvConfig, LowLevelTrainConfig]:
    """The ``fast`` env and learner configs of a low-level approach."""
    if approach not in LOWLEVEL_APPROACHES:
        raise ConfigError(f"unknown low-level approach {approach!r}")
    env = LowLevelEnvConfig(approach=approach)
    train = LowLevelTrainConfig()
    if approach == "rates":
        # its env step costs twice pure-rl's (the rate loop at 500 Hz) and the gradient steps
        # took 70 % of pure-rl's training time (measured): half as many, twice as large
        train = train.replace(minibatches=2)
    if timesteps is not None:
        train = train.replace(timesteps=timesteps)
    return env, train
