"""``cfrl train …``: train policies in simulation."""

from __future__ import annotations

from typing import Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from cfrl.cli.render import console, err_console, print_json
from cfrl.cli.render_hover import episodes_table, population_caption, population_table

app = typer.Typer(help="Train policies in simulation.", no_args_is_help=True)

APPROACH_HELP = ("closed-loop, open-loop, pure-rl (four motor commands), rates (thrust and body rates "
                 "through the firmware's PID rate loop) or discrete (DQN over ±x, ±y, ±z, stay).")


@app.command("hover")
def hover(
    approach: str = typer.Option("closed-loop", "--approach", help=APPROACH_HELP),
    config: str = typer.Option("fast", "--config", help="report (the report's setup) or fast."),
    timesteps: int | None = typer.Option(None, "--timesteps",
                                         help="Timestep budget (default: the config's)."),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    keep_zip: bool = typer.Option(False, "--keep-zip",
                                  help="Also store the SB3 zip, for resuming training only."),
    disturbance: str | None = typer.Option(None, "--disturbance", help="Train under wind: switching "
                                           "(the axis changes every K control steps) or step."),
    magnitude: float = typer.Option(0.02, "--magnitude", help="Wind force with --disturbance, N "
                                    "(the CF2X weighs 0.265 N)."),
    axes: str = typer.Option("x,z,xyz", "--axes", help="Wind axes with --disturbance: x, y, z, xyz "
                             "(one for step)."),
    switch_every: int = typer.Option(50, "--switch-every", help="switching: control steps between "
                                     "axis changes (50 = 1 s at 50 Hz)."),
    switch_order: str = typer.Option("random", "--switch-order", help="switching: random (seeded by "
                                     "--seed) or given (the --axes order)."),
    model: str | None = typer.Option(None, "--model", help="Train on this named model (cf2x or a "
                                     "calibrated one, with its identified effects between the commands "
                                     "and the rotors)."),
    randomize: bool = typer.Option(False, "--randomize", help="With --model: a fresh member of the "
                                   "population around it every episode (mass, thrust map, trim, motor "
                                   "lag, drag, battery)."),
    members: int | None = typer.Option(None, "--members", help="With --model: members of the population "
                                       "the manifest's evaluation flies (member 0 the model itself; "
                                       "default 20)."),
    gains: str | None = typer.Option(None, "--gains", help="Mellinger gain set the policy flies on (a "
                                     "closed-loop policy's deltas; a low-level one's take-off and "
                                     "landing), recorded in its manifest. Default: with a calibrated "
                                     "--model, the newest set trimmed for it (cfrl gains trim); else "
                                     "the firmware's."),
    max_wall_s: float | None = typer.Option(None, "--max-wall-s", metavar="SECONDS",
                                            help="Stop training after this much wall time, s "
                                            "(default: the preset's; pure-rl and rates fast stop at "
                                            "280 s). Recorded in the manifest's reproduce line."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Train a hover policy (target [0, 0, 1]) and write the next policies/hover/vN.

    Periodic evaluations keep the best network and stop training early once every
    evaluation episode ends within 5 cm of the target; the version's final evaluation
    adds the unseen start [3, 3, 3] (converged: < 5 cm from the start, < 10 cm from it).

    With --disturbance the policy trains, and is evaluated, under that wind (the report's
    robustness study; the wind is recorded in the manifest).

    Example: cfrl train hover --approach closed-loop --config fast --seed 0

    Example: cfrl train hover --approach rates --config fast --seed 0

    pure-rl and rates with --config fast train with PPO in torch on the batched kernel (the
    preset stops after 280 s of wall time).

    Example: cfrl train hover --disturbance switching --magnitude 0.02 --axes x,z,xyz --switch-every 50

    With --model the policy trains on that model and its effects, the periodic evaluations
    fly the model itself, and the manifest adds the model (name, sha256) and the policy's
    evaluation across --members randomised members (population seed 0; cfrl eval hover
    --model NAME --randomize reproduces it).

    pure-rl and rates with --config fast and --model: the low-level env's own randomisation
    (thrust gain, weight, motor lag around the CF2X) is off; --randomize draws a population
    member every episode instead, without it every episode flies the model itself. The
    actions are centred on the command that hovers the model through its effects (recorded
    as the policy's hover_pwm). rates commands are compensated for the battery by the
    firmware, so the rotors see at most 72 % of full PWM (70 % at cflib's 60000 thrust
    limit); pure-rl's motorPowerSet commands are not, so the battery's sag reaches the
    rotors. The manifest records which members neither can hold in the air.

    Example: cfrl train hover --approach closed-loop --model nanobench-cf21-id --randomize

    Example: cfrl train hover --approach rates --config fast --model nanobench-cf21-id --randomize
    """
    from cfrl.errors import NotConverged
    from cfrl.services.hover import not_converged_line, train_hover_job, training_wind

    wind = None
    if disturbance is not None:
        wind = training_wind(disturbance, magnitude, axes, switch_every, switch_order)

    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
               TimeElapsedColumn())
    with Progress(*columns, console=err_console, transient=True) as bar:
        task = bar.add_task(f"train {approach}", total=timesteps or 1)

        def progress(done: int, total: int, info: dict[str, Any]) -> None:
            d = info.get("eval_final_distance_max_m")
            note = f" (eval worst {100 * d:.1f} cm)" if d is not None else ""
            bar.update(task, completed=done, total=total, description=f"train {approach}{note}")

        s = train_hover_job(approach=approach, config=config, timesteps=timesteps, seed=seed,
                            progress=progress, keep_zip=keep_zip, disturbance=wind, model=model,
                            randomize=randomize, members=members, gains=gains, max_wall_s=max_wall_s)
    missed = not_converged_line(s)
    if json_out:
        print_json(s)
        if missed:
            raise NotConverged(missed)
        return
    state = "converged" if s["converged"] else "not converged"
    console.print(f"[bold]{s['version']}[/] {s['approach']} ({s['config']}): {state}, "
                  f"{s['timesteps']} timesteps in {s['wall_time_s']:.1f} s → {s['path']}")
    if wind is not None:
        console.print(f"trained and evaluated under wind: {wind.cli_flags()}", highlight=False)
    flown_on = s.get("evaluation_flown_on") or "the report's CF2X"
    console.print(episodes_table(f"evaluation ({flown_on})", s["evaluation"]))
    if s.get("population_evaluation"):
        ev = s["population_evaluation"]
        console.print(population_table(f"across the population around {ev['model']}", ev))
        console.print(population_caption(ev), highlight=False)
        if ev.get("cannot_hover_fraction") is not None:
            console.print(f"members its approach cannot hold in the air at all: "
                          f"{100 * ev['cannot_hover_fraction']:.0f} %", highlight=False)
    if missed:
        raise NotConverged(missed)
