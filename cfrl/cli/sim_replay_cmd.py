"""``cfrl sim replay`` and ``cfrl sim calibrate``: the simulation against real flights."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import typer
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from cfrl.cli.render import console, err_console, kv_table, print_json, xyz_table

LOG_HELP = ("A real flight: a cfrl log (.mcap, e.g. from cfrl logs import), a NanoBench CSV or a "
            "cfclient folder.")
CONTROLLER_HELP = ("Firmware controller to fly: pid or mellinger (default: the one the flight's data show "
                   "flew, else the one its file names, else pid).")
WINDOW_HELP = ("Samples judged: manoeuvre (default: from the hover after take-off to the hover before "
               "landing), flight (every active setpoint) or A:B (seconds).")
CORRUPT_HELP = "Use a flight even when its data are corrupt (motors beyond 65535, setpoints far off)."


def _issues(issues: list[dict]) -> None:
    for i in issues:
        err_console.print(f"[yellow]warning:[/yellow] {escape(i['message'])}")


@contextmanager
def _bar(enabled: bool, label: str) -> Iterator[Callable[[int, int], None]]:
    bar = Progress(TextColumn(label), BarColumn(), TimeElapsedColumn(), console=err_console,
                   transient=True, disable=not enabled)
    with bar:
        task = bar.add_task(label, total=1)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=max(total, 1))

        yield update


def _gap_tables(title: str, g: dict) -> None:
    console.print(xyz_table(title, [("real RMSE vs setpoints", g["real_rmse_m"]),
                                    ("sim RMSE vs setpoints", g["sim_rmse_m"]),
                                    ("path RMS difference", g["path_rms_m"])]))
    console.print(kv_table(escape("3D [m]"), {
        "real RMSE": g["real_rmse_3d_m"], "sim RMSE": g["sim_rmse_3d_m"],
        "path RMS difference": g["path_rms_3d_m"]}))


def replay(
    log: Path = typer.Argument(..., help=LOG_HELP),
    controller: str | None = typer.Option(None, "--controller", help=CONTROLLER_HELP),
    gains: str | None = typer.Option(None, "--gains", help="Mellinger gain set (firmware, report-tuned, "
                                                            "v1, latest, a file); PID flies its defaults."),
    model: str = typer.Option("cf2x", "--model", help="Airframe model: cf2x or a calibrated NAME."),
    out: Path | None = typer.Option(None, "--log", help="Write the simulated flight to this MCAP."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the --log file if it exists "
                                   "(default: an existing log is refused)."),
    fast: bool = typer.Option(False, "--fast", help="Fly on the numpy path (no CRTP, no real-time "
                                                     "pacing) instead of through the simulated Crazyflie."),
    uri: str | None = typer.Option(None, "--uri", help="The simulated Crazyflie to fly "
                                                        "(default sim://?deck=lighthouse)."),
    seconds: float | None = typer.Option(None, "--seconds", help="Replay only the first SECONDS s."),
    window: str = typer.Option("manoeuvre", "--window", help=WINDOW_HELP),
    allow_corrupt: bool = typer.Option(False, "--allow-corrupt", help=CORRUPT_HELP),
    estimate_error: bool = typer.Option(
        False, "--estimate-error", help="The simulated controller also sees the flight's own estimate "
        "error (its logged onboard estimate less the motion-capture truth: position, velocity and "
        "attitude, the attitude less the mount offset seen while the drone stood still before "
        "take-off), as the real controller did."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Fly a real flight's setpoints in simulation and show the sim-to-real gap.

    The setpoint stream is sent, timed as recorded, to the simulated Crazyflie as cflib
    Commander position setpoints, with the same firmware controller selected by parameter
    (--fast: the same controller on the numpy path, no link).  The gap is each path's
    tracking RMSE against the setpoints and the RMS difference of the two paths, over the
    manoeuvre by default (--window).  The real-time path says how late its setpoints went out.

    Example: cfrl sim replay circle.mcap --log circle-sim.mcap
    Example: cfrl sim replay flight.csv --model nanobench-cf21-fwcal --fast --estimate-error
    """
    from cfrl.services.realdata import replay as run_replay

    with _bar(True, "replaying") as progress:
        s = run_replay(log, controller, gains, model, out, fast, uri, seconds, progress, window,
                       allow_corrupt, estimate_error, overwrite).summary
    if json_out:
        print_json(s)
        return
    _issues(s["issues"])
    for w in s["warnings"]:
        err_console.print(f"[yellow]warning:[/yellow] {escape(w)}")
    where = "numpy path" if s["path"] == "fast" else escape(s["uri"])
    w = s["window"]
    _gap_tables(f"sim-to-real gap: {escape(log.name)} "
                f"({s['controller']} from {escape(s['controller_from'])}, "
                f"model {escape(s['model'])}, {where}; {escape(w['name'])} window "
                f"{w['span_s'][0]:.1f}–{w['span_s'][1]:.1f} s)", s["gap"])
    if s["path"] == "link":
        console.print(f"setpoints sent {s['setpoints_sent']}, late by {s['late_median_ms']:.1f} ms median, "
                      f"{s['late_max_ms']:.1f} ms at most (on the simulated drone's clock)")
    if s["estimate_error"]:
        m = s["estimate_mount_offset_deg"]
        console.print("flew the flight's own estimate error; attitude mount offset "
                      + ("not measured (no still rows before take-off)" if m is None else
                         "removed: roll {:.2f}°, pitch {:.2f}°, yaw {:.2f}°".format(*m)))
    elif s["estimate_error_available"]:
        console.print("this flight logged its onboard estimate beside its motion-capture truth: "
                      "--estimate-error has the simulated controller see the estimate's error, "
                      "as the real one did")
    if "out" in s:
        console.print(f"simulated flight: {escape(s['out'])}")


def calibrate(
    logs: list[Path] = typer.Argument(..., help="Real flights to fit (see replay's LOG)."),
    name: str = typer.Option("calibrated", "--name",
                             help="Name of the model to write (policies/models/NAME.json)."),
    fit: str = typer.Option("thrust_map_scale,drag_scale", "--fit",
                            help="Parameters to fit, comma-separated: thrust_map_scale, drag_scale, "
                                 "motor_tau, drag_k, thrust_curve_k."),
    holdout: list[Path] = typer.Option([], "--holdout", help="A flight to check the model on, not fitted "
                                                              "(repeatable)."),
    controller: str | None = typer.Option(None, "--controller", help=CONTROLLER_HELP),
    rounds: int = typer.Option(4, "--rounds", help="Grid refinement rounds."),
    points: int = typer.Option(5, "--points", help="Grid points per parameter and round, 4 to 64 "
                                                    "(each one a model flown through every flight; "
                                                    "memory grows with it)."),
    gains: str | None = typer.Option(None, "--gains", help="Mellinger gain set the Mellinger flights fly "
                                                            "(default firmware)."),
    window: str = typer.Option("manoeuvre", "--window", help=WINDOW_HELP),
    force: bool = typer.Option(False, "--force", help="Replace an existing model of that name."),
    effects: str = typer.Option("", "--effects", help="Identified effects to simulate, comma-separated: "
                                                      "battery, compensation, trim, thrust_curve "
                                                      "(the 2025.12 firmware's compensation and "
                                                      "thrust curve; fit drag with --fit drag_k)."),
    allow_corrupt: bool = typer.Option(False, "--allow-corrupt", help=CORRUPT_HELP),
    estimate_error: bool = typer.Option(False, "--estimate-error", help="Every candidate flies each "
                                        "flight's own logged estimate error (see sim replay)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (progress still on stderr)."),
) -> None:
    """Fit a named model (thrust map, rotor drag) to real flights.

    Candidate models fly the flights' setpoints with the same controller; the best (smallest
    path RMS difference) is saved as policies/models/NAME.json for --model NAME.

    Example: cfrl sim calibrate circle.mcap --holdout helix.mcap --name nanobench-cf21
    """
    from cfrl.services.realdata import calibrate as run_calibrate

    params = [p.strip() for p in fit.split(",") if p.strip()]
    with _bar(True, "calibrating") as progress:
        s = run_calibrate(logs, name, params, holdout, controller, rounds, points, progress, gains,
                          window, force, allow_corrupt,
                          [e.strip() for e in effects.split(",") if e.strip()],
                          estimate_error=estimate_error).summary
    for w in s["warnings"]:
        err_console.print(f"[yellow]warning:[/yellow] {escape(w)}")
    if json_out:
        print_json(s)
        return
    console.print(kv_table(f"model {escape(name)} ({s['evaluations']} candidates, {s['controller']})",
                           {**s["values"], "written": s["model_path"]}))
    t = Table(title=escape("3D path RMS difference sim vs real [m]"))
    for col in ("flight", "role", "before", "after"):
        t.add_column(col, justify="left" if col in ("flight", "role") else "right")
    for role, rows in (("fitted", s["fitted"]), ("held out", s["held_out"])):
        for r in rows:
            t.add_row(escape(r["flight"]), role, f"{r['before']['path_rms_3d_m']:.4f}",
                      f"{r['after']['path_rms_3d_m']:.4f}")
    console.print(t)


def register(app: typer.Typer) -> None:
    """Add ``replay`` and ``calibrate`` to the ``cfrl sim`` group."""
    app.command("replay")(replay)
    app.command("calibrate")(calibrate)
