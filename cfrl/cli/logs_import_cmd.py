"""``cfrl logs import``: a real flight file (NanoBench CSV, cfclient log folder) as a cfrl log."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from cfrl.cli.render import console, err_console, kv_table, print_json, xyz_table


def import_log(
    file: Path = typer.Argument(..., help="A NanoBench flight CSV or a cfclient log folder (or CSV)."),
    fmt: str | None = typer.Option(None, "--format", help="nanobench or cfclient (default: detected)."),
    out: Path | None = typer.Option(None, "--out",
                                    help="The MCAP to write (default: flight_logs/NAME.mcap)."),
    state: str = typer.Option("truth", "--state",
                              help="What /cf/state holds: truth (motion capture when the file has it) "
                                   "or estimate (the onboard state estimate)."),
    allow_corrupt: bool = typer.Option(False, "--allow-corrupt",
                                       help="Import a flight even when its data are corrupt."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the --out file if it exists "
                                   "(without it an existing log is refused)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Import a real flight file as a cfrl flight log.

    Same channels and metadata as a cfrl flight, the source recorded, so logs info/check/export
    and compare-logs work on it.  The controller that flew is told from the data (the PID's
    logged outputs are zero when the Mellinger flew); a corrupt file (motor commands beyond
    65535, setpoints metres from the drone) is refused, a recording without its landing flagged.

    Example: cfrl logs import ../shared/data/real_flights/nanobench_B2_circle_slow_rep1.csv --out circle.mcap
    """
    from cfrl.services.realdata import import_log as run_import

    s = run_import(file, fmt, out, state, allow_corrupt, overwrite).summary
    for i in s["issues"]:
        err_console.print(f"[yellow]warning:[/yellow] {escape(i['message'])}")
    if json_out:
        print_json(s)
        return
    # kv_table escapes its keys and values; titles are markup
    console.print(kv_table(f"imported {escape(s['name'])}", {
        "format": s["format"], "written": s["out"], "samples": s["samples"],
        "duration [s]": s["duration_s"],
        "flight window [s]": f"{s['flight_window_s'][0]:.2f} – {s['flight_window_s'][1]:.2f}",
        "manoeuvre [s]": f"{s['manoeuvre_window_s'][0]:.2f} – {s['manoeuvre_window_s'][1]:.2f}",
        "/cf/state from": s["state_source"],
        "controller": f"{s['controller_hint'] or 'unknown'} (from {s['controller_from'] or 'nothing'})",
        "messages": s["messages"]}))
    t = s["real_tracking"]
    console.print(xyz_table("real tracking against its setpoints",
                            [("RMSE", t["rmse_m"]), ("max error", t["max_error_m"])]))


def register(app: typer.Typer) -> None:
    """Add ``import`` to the ``cfrl logs`` group."""
    app.command("import")(import_log)
