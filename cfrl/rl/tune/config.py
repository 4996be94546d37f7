"""Configurations of the TD3 gain-tuning job: the env beside the learner, as dataclasses.

Two named configs:

* ``report`` — the report's hyperparameters (its table "Hyperparameters for PID Tuning"):
  actor and critic [50, 50], 1000 timesteps, learning rate 0.001, gains relative to the
  report's default row (``report-default``, kd_z 0.5).
* ``fast`` (the default) — the same learner, env and 1000 flights, but relative to the
  firmware defaults (the set a Crazyflie flies out of the box, so the tuned set is an
  improvement over what a user's drone has) and 100 flights per batched env step instead of
  50: half the env steps, so less Python overhead per flight (training measured 13–16 s
  against 26–28 s at load average ~3 on 2 cores, but 50 s against 56 s at load 5–7, when
  the CPU, not the overhead, is the limit), with tuned sets about as good (seeds 0–2, numpy
  physics: helix RMSE y 2.3–2.8 mm, z 4.9–5.8 mm against the report config's 2.3–2.6 and
  4.8–5.1 mm; 0 % step overshoot in all six runs).

Units: m, s, rad, unless a name says otherwise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from cfrl.control.gains import NAMED_SETS
from cfrl.errors import ConfigError
from cfrl.rl.common.td3 import TD3Config


@dataclass(frozen=True)
class TuneEnvConfig:
    """The gain-tuning env: what one episode flies and how actions become gains."""

    defaults: str = "report-default"
    """Named gain set the action is relative to (a key of ``gains.NAMED_SETS``)."""
    gain_range: float = 2.0
    """An action of ±1 multiplies a gain by ``gain_range``^±1 (log scale; 0 is the default)."""
    conservative: bool = True
    """Damping ratios never below and integral gains never above the defaults' (see
    :class:`~cfrl.rl.tune.env.GainMap`)."""
    damping_range: float = 2.0
    """With ``conservative``, the own action of kd_xy, kw_xy and kw_z may raise their loop's
    damping ratio up to this factor over the default's (1 pins it; kd_z is always pinned)."""
    zero_default_span: float = 500.0
    """Without ``conservative``, a gain whose default is 0 (ki_m_xy) is max(a, 0) · span."""
    radius: float = 0.3
    """Training circle radius (the report's helix radius), m."""
    period: float = 5.0
    """Time for one turn of the training circle, s (0.38 m/s, twice the helix's speed)."""
    altitude: float = 0.5
    """Training circle altitude (the helix's start altitude), m."""
    flight_s: float = 5.0
    """Flight time of one episode, s."""
    start_jitter_m: float = 0.02
    """Start position drawn uniformly within ± this of the circle's first point, per axis, m."""
    start_tilt_rad: float = 0.035
    """Start roll and pitch drawn uniformly within ± this (≈ 2°), rad."""
    error_cap_m: float = 0.1
    """Per-tick position error is clipped here so a diverging flight costs a bounded amount, m."""
    error_scale_m: float = 0.01
    """Reward unit: the squared error is divided by this squared (reward in cm² by default), m."""
    model: str = "cf2x"
    """Airframe the training flights fly: cf2x or a calibrated model (with its effects)."""
    randomize: bool = False
    """Each training flight a fresh drone of the population around ``model``
    (:mod:`cfrl.sim.population`) instead of the model itself."""
    trim: bool = False
    """The default set's feed-forward (``ctrlMel.mass``, ``massThrust``) from ``model``
    (:func:`cfrl.sim.trim.feed_forward`): the tuning starts from a set that holds that drone
    at its setpoint and keeps the feed-forward (it is not one of the twelve tuned gains)."""
    ticks_per_step: int | None = None
    """Firmware ticks per physics step of the training flights (:mod:`cfrl.sim.kernel`): 1
    (1 ms, a fresh gyro sample every tick, as the simulated Crazyflie) or 2 (2 ms).  None: 2
    for the default cf2x (what the shipped gain sets were tuned on), 1 for a calibrated model
    or a population, whose weaker thrust map the 2 ms scheme does not fly (measured: 0.64 m
    RMS off the training circle with thrust map 0.75, against 0.11 m at 1 ms)."""

    @property
    def physics_ticks(self) -> int:
        """``ticks_per_step`` as flown."""
        if self.ticks_per_step is not None:
            return self.ticks_per_step
        return 2 if self.model == "cf2x" and not self.randomize else 1

    def __post_init__(self) -> None:
        if self.defaults not in NAMED_SETS:
            raise ConfigError(f"unknown default gain set {self.defaults!r}; "
                              f"choose one of {', '.join(NAMED_SETS)}")
        if not self.gain_range > 1.0:
            raise ConfigError("gain_range must be > 1")
        for name in ("radius", "period", "flight_s", "error_cap_m", "error_scale_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive")
        if self.start_jitter_m < 0 or self.start_tilt_rad < 0:
            raise ConfigError("start jitter and tilt must be >= 0")
        if self.ticks_per_step not in (None, 1, 2):
            raise ConfigError("ticks_per_step must be 1 (1 ms physics) or 2 (2 ms)")


@dataclass(frozen=True)
class EvalConfig:
    """How the tuned, default and random-initial sets are judged (not trained on)."""

    backend: str = "pybullet"
    """Physics of the evaluation flights: the reference backend, not the one trained on."""
    helix_radius: float = 0.3
    helix_height: float = 0.5
    helix_duration: float = 10.0
    step_axis: str = "z"
    step_size: float = 0.5
    """Step of the step-response test, m."""
    step_settle_s: float = 1.0
    step_duration_s: float = 5.0

    def __post_init__(self) -> None:
        if self.backend not in ("pybullet", "numpy"):
            raise ConfigError(f"unknown evaluation backend {self.backend!r}; choose pybullet or numpy")
        if self.step_axis not in ("x", "y", "z"):
            raise ConfigError(f"step_axis must be x, y or z, got {self.step_axis!r}")
        for name in ("helix_radius", "helix_height", "helix_duration", "step_size", "step_duration_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive")
        if not 0.0 <= self.step_settle_s < self.step_duration_s:
            raise ConfigError("step_settle_s must lie in [0, step_duration_s)")


@dataclass(frozen=True)
class TuneConfig:
    """One named tuning job."""

    name: str
    env: TuneEnvConfig = field(default_factory=TuneEnvConfig)
    td3: TD3Config = field(default_factory=lambda: TD3Config(n_envs=50))
    eval: EvalConfig = field(default_factory=EvalConfig)
    why: str = ""
    """How this config differs from the report's, and why."""

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("a tune config needs a name")

    def with_timesteps(self, timesteps: int | None) -> TuneConfig:
        """A copy with another timestep budget (``None`` keeps it).

        A budget below the batch size shrinks ``n_envs`` to it, and the random warm-up to at
        most half the budget, so even a tiny run trains the actor.
        """
        if timesteps is None:
            return self
        if timesteps < 1:
            raise ConfigError("timesteps must be >= 1")
        td3 = dataclasses.replace(self.td3, timesteps=timesteps, n_envs=min(self.td3.n_envs, timesteps),
                                  learning_starts=min(self.td3.learning_starts, timesteps // 2))
        return dataclasses.replace(self, td3=td3)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        # written only when set, so the configs of versions made before it read back the same
        if not self.env.trim:
            del d["env"]["trim"]
        return d


REPORT = TuneConfig(
    name="report",
    env=TuneEnvConfig(defaults="report-default"),
    td3=TD3Config(timesteps=1000, learning_rate=1e-3, actor_arch=(50, 50), critic_arch=(50, 50), n_envs=50),
    why="The report's: actor/critic [50, 50], 1000 timesteps, learning rate 0.001, "
    "relative to the report's default row (kd_z 0.5).",
)

FAST = TuneConfig(
    name="fast",
    env=TuneEnvConfig(defaults="firmware"),
    td3=TD3Config(timesteps=1000, learning_rate=1e-3, actor_arch=(50, 50), critic_arch=(50, 50),
                  n_envs=100),
    why="Relative to the firmware defaults (the set a Crazyflie flies out of the box), and 100 "
    "flights per batched env step instead of 50: half the env steps, less overhead per flight.",
)

CONFIGS: dict[str, TuneConfig] = {"report": REPORT, "fast": FAST}
DEFAULT_CONFIG = "fast"


def get_config(name: str) -> TuneConfig:
    """A named config, or a :class:`ConfigError` naming the choices."""
    try:
        return CONFIGS[name]
    except KeyError:
        raise ConfigError(f"unknown tune config {name!r}; choose {' or '.join(CONFIGS)}") from None
