"""A :mod:`cfrl.sim.disturbances` schedule as the hover env's ``ForceStep`` tuple.

The env applies ``HoverEnvConfig.disturbance`` by episode time, with the same half-open rule
as :func:`cfrl.sim.disturbances.evaluate`, so the conversion is exact; it only needs to know
how long an episode can last, which the env config says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cfrl.errors import ConfigError
from cfrl.rl.hover.config import ForceStep, HoverEnvConfig
from cfrl.sim.disturbances import Disturbance, StepDisturbance, SwitchingDisturbance, parse_axes


def episode_horizon_s(env: HoverEnvConfig, steps: int | None = None) -> float:
    """The longest an episode of ``steps`` actions (default ``env.max_steps``) can last, s.

    A closed-loop or discrete action lasts at most ``step_timeout_s`` rounded up to whole
    control periods; an open-loop or pure-rl action exactly one period.  One period of
    margin keeps the last physics step inside the schedule whatever the float rounding of
    the episode clock.
    """
    n = env.max_steps if steps is None else steps
    per_action = 1
    if env.approach in ("closed-loop", "discrete"):
        per_action = max(1, int(math.ceil(env.step_timeout_s / env.period_s - 1e-9)))
    return (n * per_action + 1) * env.period_s


def force_steps(d: Disturbance | None, env: HoverEnvConfig, steps: int | None = None
                ) -> tuple[ForceStep, ...]:
    """The env's force schedule for ``d`` over an episode of ``steps`` actions (None: none)."""
    if d is None:
        return ()
    return tuple(ForceStep(s.start_s, s.duration_s, s.force_n)
                 for s in d.segments(episode_horizon_s(env, steps)))


def with_disturbance(env: HoverEnvConfig, d: Disturbance | None, steps: int | None = None) -> HoverEnvConfig:
    """``env`` with its disturbance replaced by ``d`` (validated)."""
    return env.replace(disturbance=force_steps(d, env, steps))


TRAIN_KINDS: tuple[str, ...] = ("switching", "step")
"""Disturbances ``cfrl train hover --disturbance`` offers."""


@dataclass(frozen=True)
class TrainingWind:
    """The training wind of the report's study, as ``cfrl train hover`` takes it.

    ``switching``: ``magnitude_n`` (N) along one of ``axes``, the axis changed every
    ``switch_every`` control periods (50 at 50 Hz: every second of flight), at random from
    the training seed or in the given ``order``.  ``step``: a constant force along the single
    axis in ``axes`` for the whole episode.  The schedule runs on episode time and is the
    same for every episode; a batch of training envs is at every stage of its episodes at
    once, so the replay buffer still holds every axis at every moment of an episode.
    """

    kind: str = "switching"
    magnitude_n: float = 0.02
    axes: tuple[str, ...] = ("x", "z", "xyz")
    switch_every: int = 50
    order: str = "random"

    def __post_init__(self) -> None:
        names = parse_axes(self.axes)
        if self.kind not in TRAIN_KINDS:
            raise ConfigError(f"unknown training disturbance {self.kind!r}; choose {', '.join(TRAIN_KINDS)}")
        if self.kind == "switching" and len(names) < 2:
            raise ConfigError("a switching disturbance needs at least two axes to switch between")
        if self.kind == "step" and len(names) != 1:
            raise ConfigError("a step disturbance pushes along one axis: give one with --axes")
        if not isinstance(self.switch_every, int) or self.switch_every < 1:
            raise ConfigError("--switch-every must be at least 1 control step")
        # a wind's strength: its direction is the axes' (a robustness sweep's signed magnitudes
        # are another matter, cfrl.rl.hover.robustness)
        if not self.magnitude_n >= 0.0:
            raise ConfigError(f"--magnitude must be >= 0 N (the axes give the direction), "
                              f"got {self.magnitude_n!r}")
        # normalised on construction (frozen: set through object.__setattr__)
        object.__setattr__(self, "magnitude_n", float(self.magnitude_n))
        object.__setattr__(self, "axes", names)
        self.schedule(HoverEnvConfig(), 0)  # checks the magnitude and the order

    def schedule(self, env: HoverEnvConfig, seed: int) -> Disturbance:
        """The schedule for ``env`` (its control rate), random order drawn from ``seed``."""
        if self.kind == "step":
            return StepDisturbance(self.axes[0], self.magnitude_n)
        return SwitchingDisturbance.every_control_steps(self.magnitude_n, self.switch_every, env.control_hz,
                                                        axes=self.axes, order=self.order, seed=seed)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "magnitude_n": self.magnitude_n, "axes": list(self.axes),
                "switch_every_steps": self.switch_every, "order": self.order}

    def cli_flags(self) -> str:
        """The ``cfrl train hover`` options that give this wind."""
        flags = f"--disturbance {self.kind} --magnitude {self.magnitude_n:g} --axes {','.join(self.axes)}"
        if self.kind == "switching":
            flags += f" --switch-every {self.switch_every} --switch-order {self.order}"
        return flags
