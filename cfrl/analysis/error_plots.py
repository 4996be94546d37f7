"""Tracking error against time, per axis: where millimetre differences between gain sets show.

:func:`cfrl.analysis.plots.plot_tracking` draws positions on the scale of the trajectory
(decimetres), on which sets that differ by millimetres look identical; this draws pos − ref.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cfrl.analysis.plots import save_figure  # noqa: E402


def plot_tracking_error(traces: Mapping[str, Any], out: Path, title: str = "") -> Path:
    """X, Y, Z error (mm) against time (s) for each trace (objects with ``t``, ``pos`` and
    ``ref`` in m); written as PNG to ``out``."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for label, tr in traces.items():
        err_mm = (tr.pos - tr.ref) * 1000.0
        for i, ax in enumerate(axes):
            ax.plot(tr.t, err_mm[:, i], label=label, lw=1.2)
    for i, ax in enumerate(axes):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(f"{'xyz'[i]} error [mm]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8)
    return save_figure(fig, out, title, dpi=90)
