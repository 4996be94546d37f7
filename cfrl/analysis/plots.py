"""Plots people would rather look at than read: X/Y/Z against time and 3D paths."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_tracking(traces: Mapping[str, Any], out: Path, title: str = "") -> Path:
    """X, Y, Z against time for each trace (objects with ``t``, ``pos``, ``ref``), the
    reference dashed, and the 3D paths; written as PNG to ``out``."""
    fig = plt.figure(figsize=(12, 8))
    axes = [fig.add_subplot(2, 2, i + 1) for i in range(3)]
    ax3 = fig.add_subplot(2, 2, 4, projection="3d")
    ref_drawn = False
    for label, tr in traces.items():
        for i, ax in enumerate(axes):
            ax.plot(tr.t, tr.pos[:, i], label=label)
            if not ref_drawn:
                ax.plot(tr.t, tr.ref[:, i], "k--", lw=1, label="reference")
        ax3.plot(tr.pos[:, 0], tr.pos[:, 1], tr.pos[:, 2], label=label)
        if not ref_drawn:
            ax3.plot(tr.ref[:, 0], tr.ref[:, 1], tr.ref[:, 2], "k--", lw=1, label="reference")
        ref_drawn = True
    for i, ax in enumerate(axes):
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{'xyz'[i]} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
