"""A :mod:`cfrl.sim.disturbances` schedule as the hover env's ``ForceStep`` tuple.

The env applies ``HoverEnvConfig.disturbance`` by episode time, with the same half-open rule
as :func:`cfrl.sim.disturbances.evaluate`, so the conversion is exact; it only needs to know
how long an episode can last, which the env config says.
"""

from __future__ import annotations

import math

from cfrl.rl.hover_config import ForceStep, HoverEnvConfig
from cfrl.sim.disturbances import Disturbance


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
