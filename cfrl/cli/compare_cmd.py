"""``cfrl compare-logs``: flights side by side, each against the reference recorded with it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from rich.table import Table

from cfrl.cli.render import console, err_console, print_json

_IDENTITY_ROWS = ("command", "gains", "policy", "deck", "uri", "source")
_DIGITS = {"rise_time": 3, "settling_time": 3, "overshoot": 1, "peak": 3, "duration": 2}


def _fmt(key: str, v: float | None) -> str:
    if v is None:
        return "—"
    if not math.isfinite(v):
        return "n/a"
    return f"{v:.{_DIGITS.get(key, 4)}f}"


def _table(report: Any) -> Table:
    s, comp = report.summary, report.comparison
    t = Table(title=f"compare-logs (reference: {s['reference']})",
              caption="* best in row; each flight judged from trajectory_start to trajectory_end")
    t.add_column("")
    for e in s["logs"]:
        t.add_column(escape(e["label"]) + ("" if e["complete"] else " (truncated)"), justify="right")
    t.add_row("rank", *(f"[bold]{e['rank']}[/]" for e in s["logs"]))
    t.add_row("judged as", *(e["kind"] for e in s["logs"]))
    for key in _IDENTITY_ROWS:
        if any(e.get(key) for e in s["logs"]):
            t.add_row(key, *(escape(e.get(key) or "—") for e in s["logs"]))
    t.add_section()
    for row in comp.rows():
        cells = [_fmt(row.key, v) for v in row.values]
        if row.best is not None:
            cells[row.best] = f"[bold green]{cells[row.best]} *[/]"
        t.add_row(escape(row.name), *cells)
    return t


def compare_logs(
    logs: list[Path] = typer.Argument(..., help="Two or more flight logs (.mcap)."),
    reference: str = typer.Option("auto", "--reference",
                                  help="How to judge: helix, step, hover, or auto (from each log)."),
    plot: Path | None = typer.Option(None, "--plot", help="Write X/Y/Z-vs-time and 3D overlay (PNG)."),
    drone: list[str] | None = typer.Option(
        None, "--drone", help="Which drone of a fleet log (cfrl fleet fly helix --log) to compare: "
        "given once, that drone of every fleet log (single-drone logs are read as they are); "
        "given once per log, in order, the drone of each ('-' for a single drone's log), e.g. "
        "fleet.mcap fleet.mcap --drone cf1 --drone cf2. An unknown name exits 2."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Compare flights: per-axis RMSE and max error against each log's own reference, step
    metrics for step tests, hold error for hovers; best value per row marked.  Exit 3 if a
    log was truncated (it is still compared, as far as it goes).  A fleet log is one drone's
    flight at a time (--drone).

    Example: cfrl compare-logs default.mcap tuned.mcap --plot compare.png
    """
    from cfrl.services.logs import compare_logs as run_compare

    rep = run_compare(logs, reference=reference, plot=plot, drones=drone)
    if json_out:
        print_json(rep.summary)
    else:
        console.print(_table(rep))
        if plot:
            console.print(f"plot: {escape(str(plot))}")
    for w in rep.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(str(w))}", highlight=False)
    problem = rep.problem()
    if problem is not None:
        raise problem


def register(app: typer.Typer) -> None:
    """Add ``compare-logs`` to the top-level app."""
    app.command("compare-logs")(compare_logs)
