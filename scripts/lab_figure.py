"""Print the figure of one step of ``scripts/lab_workflow.sh`` from the ``--json`` object its
cfrl command printed: ``lab_figure.py STEP FILE``.  A missed verdict is appended."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any


def _mm(r: dict[str, float]) -> str:
    return " / ".join(f"{a} {1000 * r[a]:.1f}" for a in "xyz") + " mm"


def _calibrate(d: dict[str, Any]) -> str:
    values = ", ".join(f"{k} {v:.4g}" for k, v in (d.get("values") or {}).items())
    held = [f"{r['flight']} {100 * r['after']['path_rms_3d_m']:.1f} cm (before "
            f"{100 * r['before']['path_rms_3d_m']:.1f} cm)" for r in d.get("held_out") or []]
    return f"fitted {values}" + (f"; held out: path RMS difference {', '.join(held)}" if held else "")


def _trim(d: dict[str, Any]) -> str:
    ff, h = d["feed_forward"], d["helix"]
    return (f"hover command {ff['hover_command']:.0f} counts: ctrlMel.mass {ff['mass']:.4g} kg, massThrust "
            f"{ff['mass_thrust']:.0f}; helix z RMSE {1000 * h['base']['rmse_m']['z']:.1f} mm -> "
            f"{1000 * h['trimmed']['rmse_m']['z']:.1f} mm")


def _train(d: dict[str, Any]) -> str:
    pe = d.get("population_evaluation") or {}
    final = d["evaluation"][0]["final_distance_m"]
    return (f"{d['approach']} {d['version']}: final distance {100 * final:.1f} cm "
            f"from its start on the model; unstable across {pe.get('members')} drones around it "
            f"{100 * pe.get('unstable_fraction', float('nan')):.0f} %")


def _hover(d: dict[str, Any]) -> str:
    return f"hover {d['policy']}: final distance {100 * d['final_distance_m']:.1f} cm"


FIGURES: dict[str, Callable[[dict[str, Any]], str]] = {
    "calibrate": _calibrate,
    "trim": _trim,
    "tune": lambda d: f"tuned {d['version']}: helix RMSE {_mm(d['helix_rmse_m']['tuned'])} on the model",
    "train_closed_loop": _train,
    "train_rates": _train,
    "fly_helix": lambda d: f"helix with {d['gains']}: RMSE {_mm(d['rmse_m'])}",
    "hover_closed_loop": lambda d: _hover(d),
    "hover_rates": lambda d: _hover(d),
}


def main() -> None:
    step, path = sys.argv[1], sys.argv[2]
    text = open(path).read()
    d = json.loads(text[text.index("{"):])
    try:
        line = FIGURES[step](d)
    except Exception as exc:  # noqa: BLE001 - a figure the output lacks never stops the workflow
        line = f"(no figure: {exc!r})"
    if (d.get("verdict") or {}).get("passed") is False:
        line += "  MISSED: " + d["verdict"]["reason"]
    print("  " + line)


if __name__ == "__main__":
    main()
