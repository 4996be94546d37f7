"""The tune job's judging flights: the report's helix and step tests of one gain set.

:func:`evaluate` flies both; :func:`helix_test` and :func:`step_test` are its two halves, each
a flight of its own (a fresh simulation), so that they may fly in two processes
(:mod:`cfrl.services.tune_side`) and give what :func:`evaluate` gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.analysis.metrics import StepMetrics, step_response, tracking
from cfrl.control.gains import MellingerGains
from cfrl.control.trajectories import AXES, Helix, Step
from cfrl.errors import ConfigError
from cfrl.rl.tune.config import EvalConfig
from cfrl.sim.closed_loop import FlightTrace, fly, fly_named
from cfrl.sim.models import NamedModel

LABELS = {"tuned": "tuned", "default": "default", "random": "random-initial"}
"""Each set's name in the report's tables and the figures' legends."""
SETTLE_S = 3.0
"""Hover before a test on a calibrated model, s (as :class:`cfrl.sim.population_helix.HelixTest`)."""
_NAN_STEP = StepMetrics(math.nan, math.nan, math.nan, math.nan)


@dataclass
class SetEvaluation:
    """One gain set on the two tests."""

    helix: FlightTrace
    helix_rmse_m: dict[str, float]
    helix_rmse_3d_m: float
    step: FlightTrace
    step_metrics: StepMetrics


def evaluate(gains: MellingerGains, ev: EvalConfig, named: NamedModel | None = None) -> SetEvaluation:
    """Fly the report's helix and step tests with ``gains`` on ``ev.backend``, or (``named``)
    on that calibrated model with its effects (:func:`cfrl.sim.closed_loop.fly_named`, after
    a settling hover): a set whose feed-forward is trimmed to a model is judged on it."""
    helix, rmse_m, rmse_3d_m = helix_test(gains, ev, named)
    step, sm = step_test(gains, ev, named)
    return SetEvaluation(helix=helix, helix_rmse_m=rmse_m, helix_rmse_3d_m=rmse_3d_m,
                         step=step, step_metrics=sm)


def _fly_it(traj: Any, gains: MellingerGains, ev: EvalConfig, named: NamedModel | None) -> FlightTrace:
    if named is None:
        return fly(traj, gains=gains, backend=ev.backend)
    return fly_named(traj, gains, named, settle_s=SETTLE_S)


def helix_test(gains: MellingerGains, ev: EvalConfig,
               named: NamedModel | None = None) -> tuple[FlightTrace, dict[str, float], float]:
    """:func:`evaluate`'s helix flight: the trace and its RMSE per axis and in 3D, m (a flight
    of its own, so it may fly beside the step test)."""
    if ev.step_axis not in AXES:
        raise ConfigError(f"step axis must be x, y or z, got {ev.step_axis!r}")
    helix = _fly_it(Helix(radius=ev.helix_radius, height=ev.helix_height, duration=ev.helix_duration),
                    gains, ev, named)
    tm = tracking(helix.pos, helix.ref)
    return helix, tm.rmse_m, tm.rmse_3d_m


def step_test(gains: MellingerGains, ev: EvalConfig,
              named: NamedModel | None = None) -> tuple[FlightTrace, StepMetrics]:
    """:func:`evaluate`'s step flight: the trace and its step-response metrics."""
    if ev.step_axis not in AXES:
        raise ConfigError(f"step axis must be x, y or z, got {ev.step_axis!r}")
    a = AXES[ev.step_axis]
    start = (0.0, 0.0, 0.5)
    step_traj = Step(start=start, axis=a, size=ev.step_size, t_step=ev.step_settle_s,
                     duration=ev.step_settle_s + ev.step_duration_s)
    step = _fly_it(step_traj, gains, ev, named)
    k = step.t >= ev.step_settle_s
    y = step.pos[k, a]
    try:
        sm = step_response(step.t[k] - ev.step_settle_s, y, start[a], start[a] + ev.step_size)
    except (IndexError, ValueError):
        # python-control cannot characterise a response that never rises to 90 % (a random
        # set may be that bad): report it as unmeasurable rather than fail the job.
        sm = _NAN_STEP
    if not np.all(np.isfinite(y)):
        sm = _NAN_STEP
    return step, sm
