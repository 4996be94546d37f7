"""The report's robustness evaluation: hover policies against step disturbances.

For every policy, axis and magnitude (a sweep *point*) the policy flies ``episodes`` episodes
from its training start (the first exactly there, the others within ±``jitter_m``, the same
starts for every point so the curves differ only by the wind) under a step disturbance: a
constant world-frame force held for the whole episode, as in the report's evaluation.  A
point reports the report's metric, the expected reward per step (the mean over the episode
of −‖pos + Δ − target‖², m², crash penalty included), and the final distance to the target
(m), both averaged over its episodes, plus the first episode's path for the 3D plot.

Points are independent and deterministic (the physics and the policy are; the starts are
drawn once, from ``seed``, before any point runs).  The points of one policy and axis fly as
one batch (a batched step costs about what one drone's does), and those groups run in
parallel on local processes or on a Ray cluster (:mod:`cfrl.rl.common.runner`) with the same
results as in series.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.errors import ArtifactError, ConfigError
from cfrl.rl.common.registry import resolve_gains
from cfrl.rl.common.runner import TaskProgress, run_tasks
from cfrl.rl.hover.eval import rollout
from cfrl.rl.hover.policy import HoverPolicy
from cfrl.sim.disturbances import MAX_MAGNITUDE_N, StepDisturbance, force_at, parse_axes

DEFAULT_AXES: tuple[str, ...] = ("x", "z", "xyz")
"""The report's panels: disturbance along X, along Z, along XYZ."""
DEFAULT_MAGNITUDES = "0:0.1:0.01"
"""Up to 0.1 N (38 % of the CF2X's 0.265 N weight), in 0.01 N steps.  The range spans the
closed loop's authority: a 5 cm action pulls with at most kp·Δ = 0.02 N in x/y and 0.0625 N
in z (firmware kp_xy 0.4, kp_z 1.25 N/m), the integrators add at most 0.1 N (x/y) and 0.02 N
(z), and 0.1 N sideways already needs a 21° bank.  Beyond that every policy is simply blown
away and the curves say nothing more."""


MAX_POINTS = 1000
"""The most magnitudes one sweep flies."""


def parse_magnitudes(text: str | Sequence[float]) -> tuple[float, ...]:
    """Magnitudes (N) from ``"0,0.02,0.05"`` or ``"START:STOP:STEP"`` (STOP included when the
    steps land on it), or a sequence of numbers.  Each within ±1 N; negative ones push the
    other way."""
    if isinstance(text, str):
        t = text.strip()
        try:
            if ":" in t:
                parts = [float(p) for p in t.split(":")]
                if len(parts) != 3:
                    raise ConfigError(f"--magnitudes {text!r}: START:STOP:STEP takes three numbers")
                start, stop, step = parts
                if not (all(math.isfinite(v) for v in parts) and step > 0):
                    raise ConfigError(f"--magnitudes {text!r}: STEP must be positive, all finite")
                if stop < start:
                    raise ConfigError(f"--magnitudes {text!r}: STOP is below START")
                q = (stop - start) / step + 1e-9
                if not q < MAX_POINTS:  # refused before a list of them is built (q may be inf)
                    raise ConfigError(f"--magnitudes {text!r} gives more than {MAX_POINTS} points")
                n = int(math.floor(q)) + 1
                # k·STEP from START, rounded to 1e-12 N so 0.1 reads 0.1, not 0.30000000000000004
                values = [round(start + k * step, 12) for k in range(n)]
            else:
                values = [float(p) for p in t.split(",") if p.strip()]
        except ValueError:
            raise ConfigError(f"--magnitudes {text!r}: give numbers (N), a list or START:STOP:STEP") from None
    else:
        values = [float(v) for v in text]
    if not values:
        raise ConfigError("give at least one disturbance magnitude (N)")
    if len(values) > MAX_POINTS:
        raise ConfigError(f"--magnitudes gives {len(values)} points; at most {MAX_POINTS}")
    for v in values:
        if not (math.isfinite(v) and abs(v) <= MAX_MAGNITUDE_N):
            raise ConfigError(f"disturbance magnitude {v:g} N outside ±{MAX_MAGNITUDE_N:g} N")
    return tuple(values)


@dataclass(frozen=True)
class SweepConfig:
    """What a robustness sweep flies (SI units)."""

    axes: tuple[str, ...] = DEFAULT_AXES
    magnitudes_n: tuple[float, ...] = field(default_factory=lambda: parse_magnitudes(DEFAULT_MAGNITUDES))
    """Step-disturbance magnitudes, N."""
    episodes: int = 3
    """Episodes per point (one batch)."""
    steps: int | None = None
    """Actions per episode (None: each policy's training episode length, ``max_steps``)."""
    jitter_m: float = 0.1
    """Episodes after the first start within ± this of the policy's start, per axis, m."""
    seed: int = 0
    """Seeds the jittered starts (nothing else is random)."""

    def __post_init__(self) -> None:
        axes = parse_axes(self.axes)
        mags = parse_magnitudes(self.magnitudes_n)
        if not isinstance(self.episodes, int) or self.episodes < 1:
            raise ConfigError("--episodes must be at least 1")
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps < 1):
            raise ConfigError("--steps must be at least 1")
        if not (math.isfinite(self.jitter_m) and 0.0 <= self.jitter_m <= 1.0):
            raise ConfigError("jitter must lie in [0, 1] m")
        if self.seed < 0:
            raise ConfigError("--seed must be >= 0")
        # normalised on construction (frozen: set through object.__setattr__)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "magnitudes_n", mags)

    def to_dict(self) -> dict[str, Any]:
        return {"axes": list(self.axes), "magnitudes_n": list(self.magnitudes_n),
                "episodes": self.episodes, "steps": self.steps, "jitter_m": self.jitter_m,
                "seed": self.seed, "disturbance": "step (constant world-frame force for the episode)"}


@dataclass(frozen=True)
class GroupTask:
    """The points of one policy and axis, flown as one batch of ``len(magnitudes_n)`` ×
    ``len(starts)`` episodes (a batched step costs little more than a single drone's, and
    the batch's episodes are exactly independent).  Everything a worker needs travels with
    it; only the policy's gain set is read where it runs, and checked against the sha256 the
    policy was trained with."""

    index: int
    label: str
    policy: HoverPolicy
    axis: str
    magnitudes_n: tuple[float, ...]
    starts: np.ndarray
    """(K, 3) m, the same for every magnitude."""
    steps: int
    arrive_m: float


@dataclass(frozen=True)
class PointResult:
    """What one point measured; ``t`` (T,) s and ``pos`` (T, 3) m are its first episode."""

    index: int
    policy: str
    axis: str
    magnitude_n: float
    episodes: int
    steps: int
    reward_per_step: float
    """Mean over the episodes of the expected reward per step, m²."""
    reward_per_step_std: float
    final_distance_m: float
    """Mean over the episodes, m."""
    final_distance_max_m: float
    mean_distance_m: float
    """Mean over the episodes of the time-averaged distance to the target over the first
    10 s of flight, m: independent of episode and action length, unlike reward per step."""
    reached: int
    """Episodes that came within ``arrive_m`` of the target at some point."""
    crashed: int
    start: tuple[float, float, float]
    t: np.ndarray
    pos: np.ndarray

    def row(self) -> dict[str, Any]:
        """The ``--json`` row: the issue's five columns first, then the spread."""
        return {"policy": self.policy, "axis": self.axis, "magnitude_n": self.magnitude_n,
                "reward_per_step": self.reward_per_step, "final_distance_m": self.final_distance_m,
                "reward_per_step_std": self.reward_per_step_std,
                "mean_distance_10s_m": self.mean_distance_m,
                "final_distance_max_m": self.final_distance_max_m, "episodes": self.episodes,
                "steps": self.steps, "reached": self.reached, "crashed": self.crashed}


def evaluate_group(task: GroupTask) -> list[PointResult]:
    """Fly one policy-and-axis group (a module-level function, so process pools and Ray can
    call it); one result per magnitude, in order."""
    from cfrl.rl.hover.lowlevel_eval import mean_distance
    from cfrl.rl.hover.lowlevel_eval import rollout as lowlevel_rollout
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy

    pol = task.policy
    k, mags = len(task.starts), task.magnitudes_n
    # a step disturbance lasts the whole episode: a constant force on each episode of the batch
    wind = np.concatenate([np.tile(force_at(StepDisturbance(task.axis, m), 0.0), (k, 1)) for m in mags])
    starts = np.tile(task.starts, (len(mags), 1))
    if isinstance(pol, LowLevelPolicy):
        # no controller under it, so no gain set to check
        res = lowlevel_rollout(pol.act_batch, pol.env, starts, task.steps, task.arrive_m, wind_n=wind)
    else:
        want = (pol.manifest.get("gains") or {}).get("sha256")
        gid, _, got = resolve_gains(pol.env.gains)
        if want and got != want:
            raise ArtifactError(f"policy {task.label}: gain set {gid} here is not the one it was trained "
                                f"with (sha256 {got[:12]}…, manifest {want[:12]}…)")
        env = pol.env.replace(max_steps=task.steps, disturbance=())
        res = rollout(pol.act_batch, env, starts, task.steps, task.arrive_m, wind_n=wind)
    target = np.asarray(pol.env.target, dtype=float)
    out = []
    for j, m in enumerate(mags):
        eps = res[j * k:(j + 1) * k]
        rewards = np.array([r.reward_per_step for r in eps])
        finals = np.array([r.final_distance_m for r in eps])
        out.append(PointResult(
            index=task.index + j, policy=task.label, axis=task.axis, magnitude_n=m, episodes=k,
            steps=task.steps, reward_per_step=float(rewards.mean()),
            reward_per_step_std=float(rewards.std()), final_distance_m=float(finals.mean()),
            final_distance_max_m=float(finals.max()),
            mean_distance_m=float(np.mean([mean_distance(r, target) for r in eps])),
            reached=sum(r.time_to_reach_s is not None for r in eps), crashed=sum(r.crashed for r in eps),
            start=eps[0].start, t=eps[0].t, pos=eps[0].pos))
    return out


def episode_starts(start: Sequence[float], episodes: int, jitter_m: float, seed: int) -> np.ndarray:
    """(episodes, 3) m: ``start`` itself, then seeded draws within ±``jitter_m`` of it."""
    rng = np.random.default_rng(seed)
    base = np.asarray(start, dtype=float)
    offsets = rng.uniform(-jitter_m, jitter_m, size=(episodes, 3))
    offsets[0] = 0.0
    return base + offsets


LOWLEVEL_STEPS = 1000
"""Actions per episode of a low-level policy in the sweep (10 s at 100 Hz)."""


def _is_lowlevel(pol: Any) -> bool:
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy

    return isinstance(pol, LowLevelPolicy)


def plan(policies: Sequence[tuple[str, HoverPolicy]], cfg: SweepConfig) -> list[GroupTask]:
    """The sweep's groups, policy-major then axis (their points by magnitude: the rows' order)."""
    labels = [lab for lab, _ in policies]
    if not policies:
        raise ConfigError("give at least one --policy")
    if len(set(labels)) != len(labels):
        raise ConfigError(f"policies repeat: {', '.join(labels)}")
    tasks: list[GroupTask] = []
    index = 0
    for label, pol in policies:
        # low-level policies act every 10 ms: their episodes last 10 s of flight
        steps = cfg.steps or (LOWLEVEL_STEPS if _is_lowlevel(pol) else pol.env.max_steps)
        train_cfg = pol.manifest.get("config", {}).get("train", {})
        arrive = float(train_cfg.get("goal_tol_m", 0.05))
        starts = episode_starts(pol.env.start, cfg.episodes, cfg.jitter_m, cfg.seed)
        for axis in cfg.axes:
            tasks.append(GroupTask(index, label, pol, axis, cfg.magnitudes_n, starts, steps, arrive))
            index += len(cfg.magnitudes_n)
    return tasks


def sweep(policies: Sequence[tuple[str, HoverPolicy]], cfg: SweepConfig, workers: int | None = None,
          ray_address: str | None = None, progress: TaskProgress | None = None,
          ray_env: dict[str, str] | None = None) -> list[PointResult]:
    """Every point of ``cfg`` for each ``(label, policy)``, in :func:`plan` order.

    The groups (one per policy and axis) run on ``workers`` local processes (default: every
    core; 1: in this process) or, with ``ray_address``, on a Ray cluster; the results are the
    same either way.  ``progress`` counts groups.
    """
    tasks = plan(policies, cfg)
    groups = run_tasks(evaluate_group, tasks, workers=workers, ray_address=ray_address,
                       progress=progress, ray_env=ray_env)
    return [p for g in groups for p in g]
