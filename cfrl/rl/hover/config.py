"""Configuration of the hover/navigation env (the RL configs live in ``hover_train_config``).

Everything here describes the task and how an action is executed, nothing about the learner,
in the style of mujoco_playground's ``default_config()`` beside each env.  SI units: metres,
seconds, newtons, radians.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from cfrl.errors import ConfigError

APPROACHES: tuple[str, ...] = ("closed-loop", "open-loop", "pure-rl", "discrete")
"""How an action is executed (see :mod:`cfrl.rl.hover.batch`)."""

OBSERVATION_LAYOUT: tuple[str, ...] = (
    "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz",
)
"""The report's 12-D state: position m (world), roll/pitch/yaw rad (ZYX, standard signs, not
the firmware's legacy pitch), velocity m/s (world), body rates rad/s (x forward, y left, z up)."""

PRIMITIVES: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0), (0.0, -1.0, 0.0),
    (0.0, 0.0, 1.0), (0.0, 0.0, -1.0),
)
"""Motion primitives of the ``discrete`` approach (stay, ±x, ±y, ±z), in units of the action
scale."""

PRIMITIVE_NAMES: tuple[str, ...] = ("stay", "+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class ForceStep:
    """A world-frame force (N) applied from ``start_s`` for ``duration_s`` of episode time.

    Steps that overlap add up.  A schedule of these is the disturbance (wind) model: the
    robustness study builds its schedules out of them.
    """

    start_s: float
    duration_s: float
    force_n: tuple[float, float, float]

    def to_dict(self) -> dict[str, Any]:
        return {"start_s": self.start_s, "duration_s": self.duration_s, "force_n": list(self.force_n)}


def config_kwargs(cls: type, d: dict[str, Any], what: str, vectors: tuple[str, ...]) -> dict[str, Any]:
    """The keyword arguments of the config dataclass ``cls`` from its ``to_dict`` form (as a
    manifest stores it): ConfigError naming any key ``cls`` does not have (``what`` says whose);
    the ``vectors`` (JSON lists) back to tuples of floats, None left as it is."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(d) - known
    if unknown:
        raise ConfigError(f"unknown {what} config keys: {', '.join(sorted(unknown))}")
    kw = dict(d)
    for key in vectors:
        if kw.get(key) is not None:
            kw[key] = tuple(float(v) for v in kw[key])
    return kw


@dataclass(frozen=True)
class HoverEnvConfig:
    """The hover/navigation task.

    The episode starts at ``start`` (m; the drone resting on the floor when its z is at or
    below the floor, hovering otherwise), optionally drawn uniformly from
    ``[start_low, start_high]`` with probability ``random_start_prob``; the goal is
    ``target`` (m).  An action is executed according to ``approach``.
    """

    approach: str = "closed-loop"
    target: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Hover point, m (world)."""
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Fixed start, m (the report's origin)."""
    start_low: tuple[float, float, float] | None = None
    """Lower corner of the random start box, m (None: always ``start``)."""
    start_high: tuple[float, float, float] | None = None
    """Upper corner of the random start box, m."""
    random_start_prob: float = 1.0
    """Chance that an episode draws its start from the box instead of using ``start``."""
    control_hz: float = 50.0
    """Rate at which the policy acts (and at which a closed-loop step checks arrival), Hz."""
    action_scale: float = 0.05
    """Δ = action_scale · action, m per axis (the report's 0.05)."""
    reach_tol_m: float = 0.02
    """closed-loop / discrete: the step ends when the drone is this close to pos + Δ, m.  Not
    tighter: after a move the Mellinger's slow integrators leave it ~7 mm off a setpoint for
    seconds (measured), so with 1 cm many steps would only end at the timeout."""
    step_timeout_s: float = 1.0
    """closed-loop / discrete: ... or when this much time has passed, s."""
    min_setpoint_z_m: float = 0.05
    """closed-loop / discrete: setpoints are raised to at least this height, m.  A drone
    resting on the floor cannot slide to a setpoint on it (every such step would end at the
    timeout); from the floor any move first lifts it off."""
    climb_below_m: float = 0.0
    """closed-loop / discrete / open-loop: while the drone is lower than this, m, a move's
    horizontal part is dropped and the setpoint climbs straight up (0: off, the report's
    env).  A first setpoint with a lateral offset makes the controller tilt a drone that is
    still on the floor, and a drone with a few % of thrust headroom then never lifts
    (measured: 17 of 100 randomised members around ``nanobench-cf21-fwcal`` under hover v8,
    none with the same weights climbing straight up)."""
    open_loop_zoh: bool = False
    """open-loop: compute the motor commands once per control period and hold them (a
    zero-order hold) instead of running the controller at 500 Hz through the period."""
    pwm_span: float = 0.1
    """pure-rl: motor command = hover PWM · (1 + pwm_span · action)."""
    gains: str = "firmware"
    """Mellinger gain set for the controller-based approaches (a name, version or file)."""
    max_steps: int = 100
    """Actions per episode before it is truncated."""
    bound_m: float = 6.0
    """The episode terminates when the drone is farther than this from the target, m."""
    max_tilt_rad: float = 1.2
    """... or tilted more than this (roll or pitch), rad."""
    crash_penalty: float = 100.0
    """Reward added (negated) on such a termination, in the reward's units (m²): with an
    always-negative reward an unpenalised crash would be a way out."""
    disturbance: tuple[ForceStep, ...] = field(default_factory=tuple)
    """World-frame force schedule applied through the physics' ``external_force``."""

    @property
    def period_s(self) -> float:
        """One control period, s."""
        return 1.0 / self.control_hz

    @property
    def continuous(self) -> bool:
        return self.approach != "discrete"

    def __post_init__(self) -> None:
        _check(self)

    def replace(self, **changes: Any) -> HoverEnvConfig:
        """A copy with some fields changed (validated on construction)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["disturbance"] = [s.to_dict() for s in self.disturbance]
        if not self.climb_below_m:
            # versions trained before the field existed record the same config they did
            del d["climb_below_m"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HoverEnvConfig:
        """The inverse of :meth:`to_dict` (as stored in a policy manifest); validated."""
        kw = config_kwargs(cls, d, "hover env", ("target", "start", "start_low", "start_high"))
        kw["disturbance"] = tuple(
            ForceStep(float(s["start_s"]), float(s["duration_s"]),
                      tuple(float(v) for v in s["force_n"]))  # type: ignore[arg-type]
            for s in kw.get("disturbance", ()))
        return cls(**kw)


def _vec3(name: str, v: Any) -> None:
    if v is None:
        return
    if len(v) != 3 or not all(isinstance(c, int | float) and math.isfinite(c) for c in v):
        raise ConfigError(f"{name} must be three finite numbers (m), got {v!r}")


def _check(cfg: HoverEnvConfig) -> None:
    """Check ranges and names or raise :class:`ConfigError`."""
    if cfg.approach not in APPROACHES:
        raise ConfigError(f"unknown approach {cfg.approach!r}; choose one of {', '.join(APPROACHES)}")
    for name in ("target", "start", "start_low", "start_high"):
        _vec3(name, getattr(cfg, name))
    if (cfg.start_low is None) != (cfg.start_high is None):
        raise ConfigError("start_low and start_high go together")
    if cfg.start_low is not None and cfg.start_high is not None and any(
            lo > hi for lo, hi in zip(cfg.start_low, cfg.start_high, strict=True)):
        raise ConfigError("start_low must not exceed start_high")
    if not 0.0 <= cfg.random_start_prob <= 1.0:
        raise ConfigError("random_start_prob must lie in [0, 1]")
    ratio = 500.0 / cfg.control_hz if cfg.control_hz > 0 else 0.0
    if not 1.0 <= cfg.control_hz <= 500.0 or abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError("control_hz must divide the 500 Hz controller rate (e.g. 50, 100, 250)")
    checks = [
        ("action_scale", cfg.action_scale, 0.0, 1.0),
        ("reach_tol_m", cfg.reach_tol_m, 0.0, 1.0),
        ("step_timeout_s", cfg.step_timeout_s, 0.0, 10.0),
        ("min_setpoint_z_m", cfg.min_setpoint_z_m, 0.0, 1.0),
        ("pwm_span", cfg.pwm_span, 0.0, 1.0),
        ("bound_m", cfg.bound_m, 0.0, 100.0),
        ("max_tilt_rad", cfg.max_tilt_rad, 0.0, math.pi),
    ]
    for name, v, lo, hi in checks:
        if not (isinstance(v, int | float) and lo < v <= hi):
            raise ConfigError(f"{name} must lie in ({lo:g}, {hi:g}], got {v!r}")
    if not (isinstance(cfg.climb_below_m, int | float) and 0.0 <= cfg.climb_below_m <= 1.0):
        raise ConfigError(f"climb_below_m must lie in [0, 1], got {cfg.climb_below_m!r}")
    if cfg.step_timeout_s < cfg.period_s:
        raise ConfigError("step_timeout_s must be at least one control period")
    if not isinstance(cfg.max_steps, int) or cfg.max_steps < 1:
        raise ConfigError("max_steps must be a positive integer")
    if cfg.crash_penalty < 0:
        raise ConfigError("crash_penalty must be >= 0")
    for s in cfg.disturbance:
        _vec3("disturbance force_n", s.force_n)
        if s.start_s < 0 or s.duration_s <= 0:
            raise ConfigError("a disturbance step needs start_s >= 0 and duration_s > 0")
