"""``cfrl robustness``: hover policies against step disturbances (the report's study)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from cfrl.cli.render import console, err_console, print_json


def robustness(
    policy: list[str] = typer.Option(..., "--policy", help="Hover policy (vN, latest or a folder); "
                                     "repeat to compare policies."),
    axes: str = typer.Option("x,z,xyz", "--axes", help="Disturbance axes, comma-separated: x, y, z, "
                             "xyz (the diagonal, same magnitude)."),
    magnitudes: str = typer.Option("0:0.1:0.01", "--magnitudes", help="Force magnitudes, N: a list "
                                   "0,0.02,0.05 or START:STOP:STEP (STOP included). The CF2X weighs "
                                   "0.265 N."),
    episodes: int = typer.Option(3, "--episodes", help="Episodes per point (the first from the "
                                 "policy's start, the others within ±0.1 m of it)."),
    steps: int | None = typer.Option(None, "--steps", help="Actions per episode (default: the "
                                     "policy's training episode length)."),
    plot: Path | None = typer.Option(None, "--plot", help="Write the figure (PNG): reward per step "
                                     "and final distance against magnitude, 3D paths."),
    workers: int | None = typer.Option(None, "--workers", help="Local worker processes (default: "
                                       "every core; 1 runs in this process; at most one per policy "
                                       "and axis is started)."),
    ray: str | None = typer.Option(None, "--ray", help="Run on a Ray cluster at this address "
                                   "(auto, ray://head:10001, local); needs cfrl[ray]."),
    seed: int = typer.Option(0, "--seed", help="Seed of the jittered starts."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Evaluate hover policies under a constant wind (a step disturbance held for the whole
    episode): expected reward per step and final distance against the force's magnitude,
    one curve per policy, one panel per axis, as in the report's robustness study.

    The sweep's points run in parallel on the local cores, or on a Ray cluster with --ray;
    the results are the same.

    Example: cfrl robustness --policy v1 --policy v2 --axes x,z,xyz --magnitudes 0:0.1:0.02 --plot rob.png
    """
    from cfrl.services.robustness import robustness_job

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err_console, transient=True, disable=json_out) as bar:
        task = bar.add_task("robustness sweep (policy × axis groups)", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        res = robustness_job(policies=policy, axes=axes, magnitudes=magnitudes, episodes=episodes,
                             steps=steps, plot=plot, workers=workers, ray=ray, seed=seed,
                             progress=progress)
    s = res.summary
    if json_out:
        print_json(s)
        return
    console.print(results_table(s))
    where = f"Ray at {s['ray_address']}" if s["ray_address"] else f"{s['workers']} local worker(s)"
    console.print(f"{s['points']} points in {s['wall_time_s']:.1f} s on {where}")
    if plot:
        console.print(f"plot: {escape(str(plot))}")


def results_table(s: dict) -> Table:
    """One row per axis and magnitude, a reward and a final-distance column per policy."""
    pols = [p["policy"] for p in s["policies"]]
    t = Table(title=f"step disturbance, {s['sweep']['episodes']} episode(s) per point")
    t.add_column("axis")
    t.add_column(escape("force [N]"), justify="right")
    for p in pols:
        t.add_column(escape(f"{p} reward/step"), justify="right")
        t.add_column(escape(f"{p} final [cm]"), justify="right")
    cells: dict[tuple[str, float], dict[str, dict]] = {}
    for r in s["results"]:
        cells.setdefault((r["axis"], r["magnitude_n"]), {})[r["policy"]] = r
    for (axis, mag), by in cells.items():
        row = [escape(axis), f"{mag:g}"]
        for p in pols:
            r = by.get(p)
            row += ["—", "—"] if r is None else [f"{r['reward_per_step']:.4f}",
                                                f"{100 * r['final_distance_m']:.1f}"]
        t.add_row(*row)
    return t


def register(app: typer.Typer) -> None:
    """Add ``robustness`` to the top-level app."""
    app.command("robustness")(robustness)
