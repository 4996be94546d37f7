"""Tables for hover training and evaluation results."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rich.markup import escape
from rich.table import Table


def _fmt(v: Any, scale: float = 1.0, digits: int = 2) -> str:
    return "—" if v is None else f"{v * scale:.{digits}f}"


def episodes_table(title: str, episodes: Sequence[Mapping[str, Any]]) -> Table:
    """One row per episode: start, final distance, time to reach, reward per step."""
    t = Table(title=title)
    for col in ("start [m]", "final distance [cm]", "time to reach [s]", "reward / step", "steps", "crashed"):
        t.add_column(escape(col), justify="right")  # "[cm]" is a unit, not rich markup
    for e in episodes:
        t.add_row(", ".join(f"{v:g}" for v in e["start"]), _fmt(e["final_distance_m"], 100.0, 1),
                  _fmt(e["time_to_reach_s"]), _fmt(e["reward_per_step"], digits=4), str(e["steps"]),
                  "yes" if e["crashed"] else "no")
    return t


def population_table(title: str, ev: Mapping[str, Any]) -> Table:
    """One row per start: the distribution across the population (median, worst 10 %) of the
    final distance and of the mean distance over the first 10 s, the unstable fraction, and
    the model itself (member 0)."""
    t = Table(title=title)
    for col in ("start [m]", "final median [cm]", "final worst 10 % [cm]", "mean 10 s median [cm]",
                "mean 10 s worst 10 % [cm]", "unstable", "model itself: final [cm]"):
        t.add_column(escape(col), justify="right")
    for r in ev["results"]:
        f, m, nom = r["final_distance_m"], r["mean_distance_10s_m"], r["nominal"]
        t.add_row(", ".join(f"{v:g}" for v in r["start"]), _fmt(f["median"], 100.0, 1),
                  _fmt(f["worst10"], 100.0, 1), _fmt(m["median"], 100.0, 1), _fmt(m["worst10"], 100.0, 1),
                  f"{100 * r['unstable_fraction']:.0f} %",
                  _fmt(nom["final_distance_m"], 100.0, 1) + (" (unstable)" if nom["unstable"] else ""))
    return t


def population_caption(ev: Mapping[str, Any]) -> str:
    """Which population a table is about (plain text)."""
    kind = "randomised members" if ev["randomized"] else "copies of the model"
    return (f"{ev['members']} {kind} around {ev['model']} (seed {ev['seed']}), {ev['steps']} actions per "
            f"episode; unstable: crashed or ending > {100 * ev['unstable_above_m']:.0f} cm from the target; "
            "median and worst 10 % over the stable members")
