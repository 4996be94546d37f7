"""``cfrl fly helix`` and ``cfrl fly step``: test flights on a drone (default: the simulator)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from cfrl.cli.connect_cmd import URI_HELP
from cfrl.cli.live_opt import LiveCommand, announce_live, live_option, log_config_option
from cfrl.cli.render import console, err_console, kv_table, print_json, print_sim_lateness, xyz_table
from cfrl.services.verdict import HELIX_MAX_RMSE_M, raise_if_failed

app = typer.Typer(help="Fly test trajectories on a drone: preflight, take off, fly, land, report.",
                  no_args_is_help=True)

DECK_HELP = "Positioning deck the test needs (a bare sim:// URI gets this deck): flow or lighthouse."
GAINS_HELP = ("Push and verify this gain set first (v1, latest, firmware, report-tuned, a file); "
              "default: fly the drone's current gains.")
LOG_HELP = "Record the flight to flight_logs/UTCTIME-COMMAND.mcap, or to LOG_PATH when given."
LOG_PATH_HELP = "Where --log writes (optional; after --log)."
OVERWRITE_HELP = "Replace the --log file if it exists (default: an existing log is refused)."
SETPOINTS_HELP = ("How references are streamed: shaped (position setpoints with the velocity "
                  "feed-forward folded in), position (plain), full_state (firmware that decodes it).")


def log_spec(log: bool, log_path: Path | None, overwrite: bool = False) -> Any:
    """The service's ``log`` argument from ``--log [LOG_PATH] [--overwrite]``."""
    from cfrl.errors import ConfigError

    if log_path is not None and not log:
        raise ConfigError(f"{log_path}: a log path needs --log before it")
    if overwrite:
        if not log:
            raise ConfigError("--overwrite replaces a --log file; give --log too")
        from cfrl.services.flight_run import LogTo

        return LogTo(log_path, overwrite=True)
    return log_path if log_path is not None else log


def log_failed(s: dict) -> None:
    """After the results are printed: a flight whose log could not be written (a full disk)
    still ends in an error (exit 2), with the results already on screen."""
    if s.get("log_error"):
        from cfrl.errors import LogFileError

        raise LogFileError(f"{s['log_error']}; the flight was flown and landed, its results are above")


@contextmanager
def live(enabled: bool) -> Iterator[Callable[[str, float | None], None]]:
    """A progress bar on stderr fed by the flight's status lines (quiet when disabled)."""
    progress = Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                        console=err_console, transient=True,
                        disable=not (enabled and err_console.is_terminal))
    with progress:
        task = progress.add_task("starting", total=1.0)

        def update(text: str, fraction: float | None) -> None:
            progress.update(task, description=text,
                            completed=fraction if fraction is not None else None)

        yield update


def fly_and_report(job: Callable[[Callable[[str, float | None], None]], Any], *, live_port: int | None,
                   json_out: bool, render: Callable[[dict], None], files: tuple[str, ...] = ("log",)) -> None:
    """What every flight command does around its job: say where the live view is, run
    ``job(progress)`` under a progress bar (none with ``--json``), then print the summary as
    JSON or through ``render``, the ``files`` it wrote and the simulator's lateness; a log that
    could not be written still ends in an error after the results (:func:`log_failed`), and so
    does a flight whose verdict failed (exit 7, :func:`~cfrl.services.verdict.raise_if_failed`)."""
    announce_live(live_port, json_out)
    with live(not json_out) as progress:
        s = job(progress).summary
    if json_out:
        print_json(s)
        log_failed(s)
        raise_if_failed(s)
        return
    render(s)
    for key in files:
        if s.get(key):
            console.print(f"{key}: {escape(str(s[key]))}")
    print_sim_lateness(s)
    log_failed(s)
    raise_if_failed(s)


def render_tracking(s: dict, title: str) -> None:
    """The tracking table of a flight summary, with the truth rows when there are some."""
    rows = [("RMSE (estimate)", s["rmse_m"]), ("max error (estimate)", s["max_error_m"])]
    if "truth_rmse_m" in s:
        rows += [("RMSE (true position)", s["truth_rmse_m"]),
                 ("max error (true position)", s["truth_max_error_m"])]
    if "estimate_error_rmse_m" in s:
        rows.append(("estimator error RMSE", s["estimate_error_rmse_m"]))
    console.print(xyz_table(title, rows))


@app.command("helix", cls=LiveCommand)
def helix(
    deck: str = typer.Option("flow", "--deck", help=DECK_HELP),
    height: float = typer.Option(0.5, help="Rise of the helix, m."),
    radius: float = typer.Option(0.3, help="Radius, m."),
    turns: float = typer.Option(1.0, help="Number of turns."),
    speed: float | None = typer.Option(None, help="Constant speed along the path, m/s "
                                       "(default: the path in 10 s, as `cfrl sim fly helix`)."),
    duration: float | None = typer.Option(None, help="Time along the helix, s (instead of --speed)."),
    z0: float = typer.Option(0.5, "--z0", help="Altitude of the start of the helix, m."),
    gains: str | None = typer.Option(None, "--gains", help=GAINS_HELP),
    log: bool = typer.Option(False, "--log", help=LOG_HELP),
    log_path: Path | None = typer.Argument(None, help=LOG_PATH_HELP, show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    setpoints: str = typer.Option("shaped", "--setpoints", help=SETPOINTS_HELP),
    plot: Path | None = typer.Option(None, "--plot", help="Write X/Y/Z-vs-time and 3D plot (PNG)."),
    uri: str | None = typer.Option(None, "--uri", help=URI_HELP),
    live_port: int | None = live_option(),
    log_config: list[Path] | None = log_config_option(),
    max_rmse: float = typer.Option(HELIX_MAX_RMSE_M, "--max-rmse", help="Verdict: exit 7 after the "
                                   "flight when the tracking RMSE on any axis is above this, m "
                                   "(default: a third of the 0.3 m radius; a drone that missed by "
                                   "that much did not fly the helix)."),
    uploaded: bool = typer.Option(False, "--uploaded", help="Upload the helix to the drone's "
                                  "trajectory memory and let its high-level commander fly it on "
                                  "its own clock (nothing streamed, so a busy host or a slow link "
                                  "cannot make it stale; --setpoints does not apply)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Preflight, take off, fly the report's helix at constant speed, land; per-axis tracking.

    Streamed by default (setpoints at 50 Hz); with --uploaded the drone flies it from its
    trajectory memory (fitted as polynomial pieces within 1 mm).

    Example: cfrl fly helix --deck lighthouse --gains report-tuned --log
    """
    from cfrl.services.fly import fly_helix

    fly_and_report(
        lambda progress: fly_helix(deck=deck, height=height, radius=radius, turns=turns, speed=speed,
                                   duration=duration, z0=z0, gains=gains,
                                   log=log_spec(log, log_path, overwrite),
                                   uri=uri, setpoints=setpoints, plot=plot, progress=progress,
                                   live=live_port, log_configs=log_config, max_rmse=max_rmse,
                                   uploaded=uploaded),
        live_port=live_port, json_out=json_out, files=("log", "plot"),
        render=lambda s: render_tracking(s, f"helix tracking, {s['deck']} deck, {s['speed_m_s']:.3f} m/s "
                                            f"({s['gains'] or 'current gains'})"))


@app.command("step", cls=LiveCommand)
def step(
    axis: str = typer.Option("z", help="Axis of the step: x, y or z."),
    size: float = typer.Option(0.5, help="Step size, m."),
    deck: str = typer.Option("flow", "--deck", help=DECK_HELP),
    z0: float = typer.Option(0.5, "--z0", help="Hover altitude before the step, m."),
    settle: float = typer.Option(2.0, help="Hover time before the step, s."),
    duration: float = typer.Option(4.0, help="Time judged after the step, s."),
    gains: str | None = typer.Option(None, "--gains", help=GAINS_HELP),
    log: bool = typer.Option(False, "--log", help=LOG_HELP),
    log_path: Path | None = typer.Argument(None, help=LOG_PATH_HELP, show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    setpoints: str = typer.Option("shaped", "--setpoints", help=SETPOINTS_HELP),
    uri: str | None = typer.Option(None, "--uri", help=URI_HELP),
    live_port: int | None = live_option(),
    log_config: list[Path] | None = log_config_option(),
    max_rmse: float | None = typer.Option(None, "--max-rmse", help="Verdict: exit 7 after the flight "
                                          "also when the RMSE against the step reference on any "
                                          "axis is above this, m."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """The report's step test flown: rise time, settling time, overshoot, peak.

    Verdict (exit 7 after the results, with one line): the drone must reach 90 % of the step
    and end within 10 % of it, at least 2 cm ("final error"); --max-rmse adds a bar.

    Example: cfrl fly step --axis z --size 0.5 --deck lighthouse --json
    """
    from cfrl.services.fly import fly_step

    fly_and_report(
        lambda progress: fly_step(axis=axis, size=size, deck=deck, z0=z0, settle_s=settle,
                                  duration=duration, gains=gains,
                                  log=log_spec(log, log_path, overwrite), uri=uri,
                                  setpoints=setpoints, progress=progress, live=live_port,
                                  log_configs=log_config, max_rmse=max_rmse),
        live_port=live_port, json_out=json_out,
        render=lambda s: console.print(kv_table(f"step {size:+g} m along {axis} ({s['deck']} deck)", {
            "rise time [s]": s["rise_time_s"], "settling time [s]": s["settling_time_s"],
            "overshoot [%]": 100 * s["overshoot"], "peak [× step]": s["peak"],
            "final error [cm]": 100 * s["final_error_m"]})))
