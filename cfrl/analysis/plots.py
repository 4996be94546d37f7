"""Plots people would rather look at than read: X/Y/Z against time and 3D paths."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save_figure(fig: Any, out: Path, title: str = "", dpi: int = 100) -> Path:
    """Title, lay out, write ``fig`` as PNG to ``out`` (parents created) and close it."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def label_3d(ax: Any) -> None:
    """Metre labels on a 3D axis."""
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def _xyz_figure() -> tuple[Any, list[Any], Any]:
    """X, Y, Z-against-time panels and a 3D panel."""
    fig = plt.figure(figsize=(12, 8))
    axes = [fig.add_subplot(2, 2, i + 1) for i in range(3)]
    return fig, axes, fig.add_subplot(2, 2, 4, projection="3d")


def _label_xyz(axes: list[Any], ax3: Any, t_label: str) -> None:
    for i, ax in enumerate(axes):
        ax.set_xlabel(t_label)
        ax.set_ylabel(f"{'xyz'[i]} [m]")
        ax.grid(True, alpha=0.3)
    label_3d(ax3)


def plot_tracking(traces: Mapping[str, Any], out: Path, title: str = "") -> Path:
    """X, Y, Z against time for each trace (objects with ``t``, ``pos``, ``ref``), the
    reference dashed, and the 3D paths; written as PNG to ``out``."""
    fig, axes, ax3 = _xyz_figure()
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
    _label_xyz(axes, ax3, "t [s]")
    axes[0].legend(fontsize=8)
    return save_figure(fig, out, title)


def plot_compare(results: Sequence[Any], out: Path, title: str = "") -> Path:
    """Overlay flights aligned on their trajectory start: X, Y, Z against time and the 3D
    paths.  ``results`` have ``label``, ``t`` (s from trajectory start), ``pos`` and ``ref``
    (K, 3) m, e.g. :class:`cfrl.analysis.compare.FlightResult`.  Each flight's own reference
    is drawn dashed in its colour, since flights need not share one.  Written as PNG."""
    fig, axes, ax3 = _xyz_figure()
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, r in enumerate(results):
        c = colors[n % len(colors)]
        for i, ax in enumerate(axes):
            ax.plot(r.t, r.pos[:, i], color=c, label=r.label)
            ax.plot(r.t, r.ref[:, i], "--", color=c, lw=1, alpha=0.6)
        ax3.plot(r.pos[:, 0], r.pos[:, 1], r.pos[:, 2], color=c, label=r.label)
        ax3.plot(r.ref[:, 0], r.ref[:, 1], r.ref[:, 2], "--", color=c, lw=1, alpha=0.6)
    _label_xyz(axes, ax3, "t from trajectory start [s]")
    axes[0].legend(fontsize=8, title="dashed: each flight's reference", title_fontsize=7)
    return save_figure(fig, out, title)
