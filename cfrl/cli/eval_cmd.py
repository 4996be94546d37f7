"""``cfrl eval …``: evaluate stored policies in simulation."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from cfrl.cli.render import console, err_console, print_json
from cfrl.cli.render_hover import episodes_table

app = typer.Typer(help="Evaluate stored policies in simulation.", no_args_is_help=True)


@app.command("hover")
def hover(
    policy: str = typer.Option("latest", "--policy", help="Version (v1, latest) or a version folder."),
    start: tuple[float, float, float] | None = typer.Option(
        None, "--start", help="Start x y z, m (default: the training start and the unseen [3, 3, 3])."),
    episodes: int = typer.Option(1, "--episodes", help="Episodes per start (others jittered ±0.1 m)."),
    max_steps: int | None = typer.Option(None, "--steps", "--max-steps",
                                         help="Actions per episode (default: the policy's; "
                                         "--max-steps is the older name)."),
    plot: Path | None = typer.Option(None, "--plot", metavar="FILE", help="Write the 3D trajectories (PNG)."),
    model: str | None = typer.Option(None, "--model", help="Fly a population around this named model "
                                     "(cf2x or a calibrated one, with its identified effects) instead."),
    randomize: bool = typer.Option(False, "--randomize", help="With --model: randomised members (mass, "
                                   "thrust map, trim, motor lag, drag, battery); else copies of the model."),
    members: int | None = typer.Option(None, "--members", help="With --model: members (member 0 the model "
                                       "itself; default 20)."),
    seed: int = typer.Option(0, "--seed", help="The population's seed (--model), else the jittered "
                             "starts' (--episodes > 1)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Fly a stored hover policy in simulation: final distance, time to reach, reward per step.

    The weights are checked against the manifest's sha256 before use.

    With --model the policy flies its training start and [3, 3, 3] on every member of a
    population around the model: per start the median and worst 10 % (90th percentile) of
    the final distance and of the mean distance over 10 s, and the unstable fraction (what a
    manifest trained with --model records); low-level policies fly it on their own env, the
    actions centred on their manifest's hover command, and the table adds the members their
    approach cannot hold in the air at all. A low-level policy trained with --model is
    evaluated on that model without --model too.

    Example: cfrl eval hover --policy v1 --start 3 3 3 --plot hover.png

    Example: cfrl eval hover --policy v1 --model nanobench-cf21-id --randomize --members 20
    """
    if model is not None or randomize or members is not None:
        _population(policy, model, randomize, members, seed, max_steps, start, episodes, plot, json_out)
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from cfrl.services.hover import eval_hover_job

    bar = Progress(TextColumn("evaluating"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   console=err_console, transient=True, disable=json_out or not err_console.is_terminal)
    with bar:
        task = bar.add_task("evaluating", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        s = eval_hover_job(policy=policy, start=start, episodes=episodes, steps=max_steps, plot=plot,
                           progress=progress, seed=seed)
    if json_out:
        print_json(s)
        return
    on = f" on {s['flown_on']}" if s.get("flown_on") else ""
    console.print(episodes_table(f"policy {s['policy']} ({s['approach']}){on}, target {s['target']}",
                                 s["episodes"]))
    if plot:
        console.print(f"plot: {escape(str(plot))}")


def _population(policy: str, model: str | None, randomize: bool, members: int | None, seed: int,
                max_steps: int | None, start: object, episodes: int, plot: Path | None,
                json_out: bool) -> None:
    import contextlib

    from cfrl.cli.render_hover import population_caption, population_table
    from cfrl.errors import ConfigError
    from cfrl.services.hover_population import DEFAULT_MEMBERS, eval_hover_population_job

    if model is None:
        flag = "--randomize" if randomize else "--members"
        raise ConfigError(f"{flag} needs --model NAME (the model the population is drawn around)")
    if start is not None or episodes != 1 or plot is not None:
        raise ConfigError("--model flies the fixed starts (the training start and 3 3 3): "
                          "--start, --episodes and --plot do not apply")
    busy = contextlib.nullcontext() if json_out else err_console.status("flying the population")
    with busy:
        n = DEFAULT_MEMBERS if members is None else members
        s = eval_hover_population_job(policy, model, randomize, n, seed, max_steps)
    if json_out:
        print_json(s)
        return
    ev = s["population"]
    console.print(population_table(f"policy {s['policy']} ({s['approach']}) on {ev['model']}", ev))
    console.print(population_caption(ev), highlight=False)
    if ev.get("cannot_hover_fraction") is not None:
        console.print(f"members its approach cannot hold in the air at all: "
                      f"{100 * ev['cannot_hover_fraction']:.0f} %", highlight=False)
