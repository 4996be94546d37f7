"""``cfrl sim …``: closed-loop simulation without a link (and the CRTP simulator server)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from cfrl.cli.render import console, kv_table, print_json, xyz_table

app = typer.Typer(help="Fly tests in simulation (no link) and serve a simulated Crazyflie.",
                  no_args_is_help=True)
fly_app = typer.Typer(help="Fly a test trajectory in the closed-loop simulation.",
                      no_args_is_help=True)
app.add_typer(fly_app, name="fly")

GAINS_HELP = "Gain set: firmware, report-default, report-tuned, a version (v1, latest) or a file."
BACKEND_HELP = "Physics backend: pybullet (reference) or numpy (fast)."
MODEL_HELP = "Airframe model: cf2x (built in) or a calibrated model under policies/models."


@fly_app.command("helix")
def helix(
    gains: str = typer.Option("firmware", "--gains", help=GAINS_HELP),
    backend: str = typer.Option("pybullet", "--backend", help=BACKEND_HELP),
    height: float = typer.Option(0.5, help="Rise of the helix, m."),
    radius: float = typer.Option(0.3, help="Radius, m."),
    turns: float = typer.Option(1.0, help="Number of turns."),
    duration: float = typer.Option(10.0, help="Flight time along the helix, s."),
    model: str = typer.Option("cf2x", "--model", help=MODEL_HELP),
    plot: Path | None = typer.Option(None, "--plot", help="Write X/Y/Z-vs-time and 3D plot (PNG)."),
    ground_effect: bool = typer.Option(False, "--ground-effect", help="Simulate ground effect."),
    drag: bool = typer.Option(False, "--drag", help="Simulate rotor drag."),
    gui: bool = typer.Option(False, "--gui", help="Show the pybullet window (needs a display)."),
    log: bool = typer.Option(False, "--log", help="Record the flight as an MCAP flight log, to "
                             "flight_logs/UTCTIME-sim-fly-helix.mcap or to LOG_PATH when given."),
    log_path: Path | None = typer.Argument(None, help="Where --log writes (optional; after --log).",
                                           show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the --log file if it exists "
                                   "(default: an existing log is refused)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Fly the report's helix (0.5 m rise, 0.3 m radius, one turn) and report tracking error.

    Example: cfrl sim fly helix --gains report-tuned --plot helix.png
    """
    from cfrl.errors import ConfigError
    from cfrl.services.sim_runs import sim_helix

    if log_path is not None and not log:
        raise ConfigError(f"{log_path}: a log path needs --log before it")
    if log and log_path is None:
        from cfrl.services.flight_run import default_log_path

        log_path = default_log_path("sim fly helix")
    res = sim_helix(gains=gains, backend=backend, height=height, radius=radius, turns=turns,
                    duration=duration, model=model, plot=plot, ground_effect=ground_effect,
                    drag=drag, gui=gui, log=log_path, overwrite=overwrite)
    s = res.summary
    if json_out:
        print_json(s)
        return
    console.print(xyz_table(f"helix tracking ({s['gains']}, {backend})",
                            [("RMSE", s["rmse_m"]), ("max error", s["max_error_m"])]))
    for key in ("plot", "log"):
        if key in s:
            console.print(f"{key}: {escape(str(s[key]))}")


@app.command("step")
def step(
    axis: str = typer.Option("z", help="Axis of the step: x, y or z."),
    size: float = typer.Option(0.5, help="Step size, m."),
    gains: str = typer.Option("firmware", "--gains", help=GAINS_HELP),
    backend: str = typer.Option("pybullet", "--backend", help=BACKEND_HELP),
    model: str = typer.Option("cf2x", "--model", help=MODEL_HELP),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """The report's step test: rise time, settling time, overshoot, peak (python-control).

    Example: cfrl sim step --axis z --size 0.5 --json
    """
    from cfrl.services.sim_runs import sim_step

    s = sim_step(gains=gains, axis=axis, size=size, backend=backend, model=model).summary
    if json_out:
        print_json(s)
        return
    console.print(kv_table(f"step {size:+g} m along {axis} ({s['gains']})", {
        "rise time [s]": s["rise_time_s"], "settling time [s]": s["settling_time_s"],
        "overshoot [%]": 100 * s["overshoot"], "peak [× step]": s["peak"]}))


# The CRTP simulator server registers itself here (cfrl.cli.sim_serve_cmd).
from cfrl.cli.live_opt import LiveCommand  # noqa: E402
from cfrl.cli.sim_serve_cmd import serve  # noqa: E402

app.command("serve", cls=LiveCommand)(serve)

# cfrl sim replay / cfrl sim calibrate (cfrl.cli.sim_replay_cmd): the sim against real flights.
from cfrl.cli.sim_replay_cmd import register as _register_replay  # noqa: E402

_register_replay(app)
