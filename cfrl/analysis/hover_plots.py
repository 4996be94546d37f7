"""Plots of hover training and evaluation: the learning curve and 3D trajectories.

As in the report's figures: the curve plots expected reward per step against timesteps, the
trajectory plot draws each path with its start in red and the goal in green.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_learning_curve(rows: Sequence[Mapping[str, float]], out: Path, title: str = "") -> Path:
    """Reward per step (training episodes and deterministic evaluation) and the evaluation's
    final distance (m) against timesteps; PNG to ``out``."""
    t = np.array([r["timesteps"] for r in rows], dtype=float)

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in rows], dtype=float)

    ev = np.isfinite(col("eval_reward_per_step"))  # rows between evaluations have none
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.plot(t, col("train_reward_per_step"), ".-", label="training (with exploration noise)")
    ax1.plot(t[ev], col("eval_reward_per_step")[ev], "o-", label="evaluation")
    ax1.set_ylabel("expected reward per step [m²]")
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax2.semilogy(t[ev], np.maximum(col("eval_final_distance_max_m")[ev], 1e-4), "o-", label="worst")
    ax2.semilogy(t[ev], np.maximum(col("eval_final_distance_mean_m")[ev], 1e-4), "o-", label="mean")
    ax2.set_ylabel("final distance [m]")
    ax2.set_xlabel("timesteps")
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3, which="both")
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def plot_trajectories_3d(paths: Sequence[Any], target: Sequence[float], out: Path,
                         title: str = "") -> Path:
    """One 3D panel per path (objects with ``pos`` (T, 3) m and ``start``): the path, its
    start in red, the goal in green; PNG to ``out``."""
    k = max(1, len(paths))
    fig = plt.figure(figsize=(5.5 * k, 5))
    for i, p in enumerate(paths):
        ax = fig.add_subplot(1, k, i + 1, projection="3d")
        pos = np.asarray(p.pos)
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="tab:blue", lw=1.5)
        ax.scatter(*pos[0], color="red", s=50, label="start")
        ax.scatter(*target, color="green", s=50, label="goal")
        # equal spans on all axes (at least 1 m), so centimetre jitter looks like centimetres
        pts = np.vstack([pos, np.asarray(target, dtype=float)[None]])
        mid = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        half = max(0.5, 0.5 * float(np.max(pts.max(axis=0) - pts.min(axis=0))))
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(max(0.0, mid[2] - half), max(0.0, mid[2] - half) + 2 * half)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        s = ", ".join(f"{v:g}" for v in p.start)
        ax.set_title(f"start [{s}]: final {p.final_distance_m * 100:.1f} cm", fontsize=9)
        if i == 0:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
