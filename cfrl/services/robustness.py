"""``cfrl robustness``: the report's disturbance study on stored hover policies.

Loads every policy through the registry (each file's sha256 checked), runs the sweep of
:mod:`cfrl.rl.hover.robustness` on local processes or a Ray cluster, and optionally draws the
figure.  The summary's ``results`` are the rows the issue names (``policy``, ``axis``,
``magnitude_n``, ``reward_per_step``, ``final_distance_m``) plus their spread.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.errors import ConfigError
from cfrl.rl.common.registry import policies_root
from cfrl.rl.common.runner import TaskProgress, executor_name, local_cores
from cfrl.rl.hover.policy import HoverPolicy
from cfrl.rl.hover.robustness import (
    DEFAULT_AXES,
    DEFAULT_MAGNITUDES,
    PointResult,
    SweepConfig,
    parse_magnitudes,
    plan,
    sweep,
)
from cfrl.services.inputs import MAX_EPISODES, MAX_SEED, MAX_STEPS, require_at_most
from cfrl.services.outputs import check_output, write_with


@dataclass(frozen=True)
class RobustnessResult:
    """The JSON-ready ``summary`` and the points themselves (with their paths)."""

    summary: dict[str, Any]
    points: list[PointResult]


def _labelled(specs: Sequence[str], root: Path | None, labels: Sequence[str] | None
              ) -> list[tuple[str, HoverPolicy]]:
    from cfrl.rl.hover.policy import load_any_policy

    pols = [load_any_policy(s, root) for s in specs]
    if labels is not None:
        if len(labels) != len(pols):
            raise ConfigError("give one label per policy")
        return list(zip(labels, pols, strict=True))
    names = [p.name for p in pols]
    # two folders can both be called v1: then the row labels are the specs as given
    labels = names if len(set(names)) == len(names) else [str(s) for s in specs]
    return list(zip(labels, pols, strict=True))


def training_disturbance(pol: HoverPolicy) -> dict[str, Any] | None:
    """What the policy was trained against: the manifest's ``disturbance`` record, else a
    summary of its env's force schedule, else None (trained without disturbance)."""
    rec = pol.manifest.get("disturbance")
    if rec:
        return dict(rec)
    steps = getattr(pol.env, "disturbance", ())  # low-level policies train calm
    if not steps:
        return None
    peak = max(float(np.linalg.norm(s.force_n)) for s in steps)
    return {"kind": "force steps", "count": len(steps), "max_magnitude_n": peak}


def robustness_job(policies: Sequence[str], axes: str | Sequence[str] = DEFAULT_AXES,
                   magnitudes: str | Sequence[float] = DEFAULT_MAGNITUDES, episodes: int = 3,
                   steps: int | None = None, plot: Path | None = None, workers: int | None = None,
                   ray: str | None = None, seed: int = 0, root: Path | None = None,
                   progress: TaskProgress | None = None, labels: Sequence[str] | None = None
                   ) -> RobustnessResult:
    """Sweep ``policies`` (``vN``, ``latest`` or folders) over step disturbances along
    ``axes`` at ``magnitudes`` (N; a list or ``START:STOP:STEP``).

    ``workers`` local processes (default: every core) or, with ``ray`` (an address such as
    ``auto``, ``ray://head:10001`` or ``local``), a Ray cluster; the rows are the same.
    ``labels`` name the policies in the rows (default: their version names)."""
    if not policies:
        raise ConfigError("give at least one --policy")
    check_output(plot, "--plot")
    require_at_most("--episodes", episodes, MAX_EPISODES, "per point")
    require_at_most("--steps", steps, MAX_STEPS, "actions per episode")
    require_at_most("--seed", seed, MAX_SEED, "(a 32-bit seed)")
    cfg = SweepConfig(axes=tuple(axes.split(",")) if isinstance(axes, str) else tuple(axes),
                      magnitudes_n=parse_magnitudes(magnitudes), episodes=episodes, steps=steps,
                      seed=seed)
    labelled = _labelled(policies, root, labels)
    n_groups = len(plan(labelled, cfg))
    # Ray workers get the policies root as an absolute path: a stored gain set under it is
    # read there (and checked against the policy's sha256)
    ray_env = {"CFRL_POLICIES": str((root or policies_root()).resolve())}
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    points = sweep(labelled, cfg, workers=workers, ray_address=ray, progress=progress, ray_env=ray_env)
    wall = time.perf_counter() - t0
    summary: dict[str, Any] = {
        "command": "robustness",
        "policies": [{"policy": lab, "version": p.name, "path": str(p.path), "approach": p.approach,
                      "weights_sha256": p.weights_sha256, "target": p.target.tolist(),
                      "start": list(p.env.start), "trained_with_disturbance": training_disturbance(p)}
                     for lab, p in labelled],
        "sweep": cfg.to_dict(),
        "executor": executor_name(workers, ray, n_groups),
        "workers": None if ray else max(1, min(workers or local_cores(), n_groups)),
        "ray_address": ray,
        "groups": n_groups,
        "points": len(points),
        "wall_time_s": wall,
        "loadavg_1min_before": load0,
        "results": [p.row() for p in points],
    }
    if plot is not None:
        from cfrl.analysis.robustness_plots import plot_robustness

        names = ", ".join(lab for lab, _ in labelled)
        write_with(Path(plot), lambda tmp: plot_robustness(
            points, labelled[0][1].env.target, tmp, f"robustness to step disturbances: {names}"), "--plot")
        summary["plot"] = str(plot)
    return RobustnessResult(summary=summary, points=points)
