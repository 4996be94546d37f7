"""``cfrl logs info|check|export``: look inside flight logs (MCAP).

Every command reads a truncated log as far as it goes, shows what it recovered, warns, and
then exits 3; a file that is not MCAP, or has no flight, exits 2 with one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from rich.table import Table

from cfrl.cli.render import console, err_console, kv_table, print_json

app = typer.Typer(help="Inspect flight logs: summary, integrity check, CSV export.",
                  no_args_is_help=True)

FILE_HELP = "A flight log (.mcap) written by a cfrl flight command."
JSON_HELP = "Print one JSON object."


def _finish(report: Any) -> None:
    """Warnings to stderr, then the exit-3 error if a log was cut short."""
    for w in report.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(str(w))}", highlight=False)
    problem = report.problem()
    if problem is not None:
        raise problem


@app.command("info")
def info(
    file: Path = typer.Argument(..., help=FILE_HELP),
    drone: str | None = typer.Option(None, "--drone", help="In a fleet log (cfrl fleet fly helix "
                                     "--log): this drone's flight, as if it had its own log (its "
                                     "name in the fleet file or its topic prefix). An unknown "
                                     "name exits 2."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Summary of a flight log: duration, channels and message counts, metadata, events. A fleet
    log (one file, every drone under its own topic prefix) shows its drones (also "drones" in
    --json) and every channel; --drone NAME shows one drone's flight.

    Example: cfrl logs info flight_logs/20250101T120000Z-fly-helix.mcap
    """
    from cfrl.services.logs import log_info

    rep = log_info(file, drone)
    s = rep.summary
    if json_out:
        print_json(s)
    else:
        rows = {"drones": ", ".join(s["drones"])} if s["drones"] else {}
        if s["drone"]:
            rows["drone"] = s["drone"]
        console.print(kv_table(f"flight log {file.name}", {
            **rows, "complete": "yes" if s["complete"] else "no (truncated or corrupt)",
            "duration [s]": s["duration_s"], "messages": s["messages"],
            "size [bytes]": f"{s['file_size']:,}"}))
        ch = Table(title="channels")
        for col in ("topic", "schema"):
            ch.add_column(col)
        ch.add_column("messages", justify="right")
        for c in s["channels"]:
            ch.add_row(escape(c["topic"]), escape(c["schema"]), str(c["count"]))
        console.print(ch)
        for name, record in s["metadata"].items():
            console.print(kv_table(f"metadata: {escape(name)}",
                                   dict(record)))
        if s["attachments"]:
            console.print(kv_table(escape("attachments [bytes]"),
                                   {a["name"]: a["size"] for a in s["attachments"]}))
        ev = Table(title="events")
        ev.add_column(escape("t [s]"), justify="right")
        ev.add_column("phase")
        ev.add_column("detail")
        for e in s["events"]:
            ev.add_row(f"{e['t_s']:.2f}", e["phase"], escape(e["detail"]))
        console.print(ev)
    _finish(rep)


@app.command("check")
def check(
    file: Path = typer.Argument(..., help=FILE_HELP),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Integrity check: exit 0 if complete, 3 if truncated or corrupt but partly readable,
    2 if not MCAP or no flight in it.

    Example: cfrl logs check flight.mcap && echo intact
    """
    from cfrl.services.logs import log_check

    rep = log_check(file)
    s = rep.summary
    if json_out:
        print_json(s)
    elif s["ok"]:
        console.print(f"[green]ok[/]: {escape(str(file))} is complete ({s['messages']} messages, "
                      f"{s['duration_s']:.1f} s of flight)", highlight=False)
    else:
        console.print(f"[yellow]damaged[/]: {escape(str(file))}: "
                      f"{s['bytes_read']:,} of {s['file_size']:,} bytes "
                      f"readable, {s['state_samples']} state samples ({s['duration_s']:.1f} s) "
                      "recovered", highlight=False)
    _finish(rep)


@app.command("export")
def export(
    file: Path = typer.Argument(..., help=FILE_HELP),
    csv: bool = typer.Option(False, "--csv", help="Write one CSV per raw log block (cfclient style)."),
    out: Path | None = typer.Option(None, "--out", help="Folder for the files (default: beside FILE)."),
    drone: str | None = typer.Option(None, "--drone", help="In a fleet log: this drone's blocks "
                                     "(needed there; an unknown name exits 2)."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Export the raw cflib log blocks: Timestamp (onboard ms), group.var columns, host_time_s.

    Example: cfrl logs export flight.mcap --csv --out csv/
    """
    from cfrl.errors import ConfigError
    from cfrl.services.logs import log_export_csv

    if not csv:
        raise ConfigError("choose an export format: --csv")
    rep = log_export_csv(file, out, drone)
    s = rep.summary
    if json_out:
        print_json(s)
    else:
        t = Table(title=f"CSV files from {file.name}")
        for col in ("block", "rows", "file"):
            t.add_column(col, justify="right" if col == "rows" else "left")
        for f in s["files"]:
            t.add_row(f["block"], str(f["rows"]), f["path"])
        console.print(t)
    _finish(rep)


from cfrl.cli.logs_import_cmd import register as _register_import  # noqa: E402  (cfrl logs import)

_register_import(app)
