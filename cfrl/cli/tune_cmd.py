"""``cfrl tune --sim`` (top-level, via :func:`register`) and ``cfrl gains list|show`` (``app``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from cfrl.cli.render import console, digest, err_console, kv_table, print_json
from cfrl.errors import ConfigError

app = typer.Typer(help="Versioned gain sets under policies/gains (made by cfrl tune --sim).",
                  no_args_is_help=True)

_SETS = (("tuned", "tuned"), ("default", "default"), ("random", "random-initial"))


def _num(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    return "—" if v is None else f"{scale * v:.{digits}f}"


def _result_tables(s: dict[str, Any]) -> list[Table]:
    helix = Table(title=f"helix tracking RMSE ({s['version']})")
    helix.add_column("set")
    for a in "xyz":
        helix.add_column(escape(f"{a} [mm]"), justify="right")
    for key, label in _SETS:
        r = s["helix_rmse_m"].get(key)
        if r is not None:
            helix.add_row(label, *(_num(r[a], 1000.0, 2) for a in "xyz"))
    step = Table(title="step response (python-control)")
    step.add_column("metric")
    for _, label in _SETS:
        step.add_column(label, justify="right")
    for key, name, scale in (("rise_time_s", "rise time [s]", 1.0),
                             ("settling_time_s", "settling time [s]", 1.0),
                             ("overshoot", "overshoot [%]", 100.0), ("peak", "peak [× step]", 1.0)):
        step.add_row(escape(name), *(_num(s["step"][k][key], scale) for k, _ in _SETS))
    return [helix, step]


def tune(
    sim: bool = typer.Option(False, "--sim", help="Tune in simulation (the only mode)."),
    config: str = typer.Option("fast", "--config", help="report (the paper's hyperparameters) or fast."),
    timesteps: int | None = typer.Option(None, "--timesteps",
                                         help="Flights to train on (default: the config's)."),
    seed: int = typer.Option(0, "--seed", help="Random seed; same seed, same gain set."),
    model: str = typer.Option("cf2x", "--model", help="Airframe to train on: cf2x or a calibrated NAME "
                                                      "(with its identified effects)."),
    randomize: bool = typer.Option(False, "--randomize", help="Train on a fresh drone of the population "
                                                              "around --model every flight."),
    trim: bool | None = typer.Option(None, "--trim/--no-trim", help="Start from the firmware defaults "
                                     "with the model's feed-forward (ctrlMel.mass, massThrust; see "
                                     "cfrl gains trim) and keep it; judge the helix and step tests on "
                                     "the model. Default: on for any --model but cf2x."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Tune the Mellinger gains with TD3 in simulation; write the next gain version.

    TD3 trains on a circle; the tuned, default and random-initial sets are then flown on the
    report's helix and step tests, and policies/gains/vN gets gains.json, the cfclient YAML,
    report.json/.md and plots.  With --model (and --randomize) the training flights fly that
    calibrated model (a fresh drone around it each flight) and the tuned set is judged against
    the firmware defaults across 100 drones around it; the manifest records that evaluation.

    Example: cfrl tune --sim --config report --seed 0
    Example: cfrl tune --sim --model nanobench-cf21 --randomize
    """
    from cfrl.services.tune import tune_sim

    if not sim:
        raise ConfigError("tuning runs in simulation only: pass --sim")
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err_console, transient=True) as bar:
        tasks: dict[str, Any] = {}

        def progress(phase: str, done: int, total: int) -> None:
            if phase not in tasks:
                label = {"train": "training TD3 (flights)", "population": "flying the population"}.get(
                    phase, "evaluating gain sets")
                tasks[phase] = bar.add_task(label, total=total)
            bar.update(tasks[phase], completed=done, total=total)

        out = tune_sim(config=config, timesteps=timesteps, seed=seed, progress=progress, model=model,
                       randomize=randomize, trim=trim)
    s = out.summary
    if json_out:
        print_json(s)
        return
    for table in _result_tables(s):
        console.print(table)
    if s.get("population"):
        console.print(population_table(s["population"]))
    verdict = "yes" if s["checks"]["all"] else "NO"
    # the helix and step checks fly the report's CF2X, or the model itself for a trimmed set;
    # a set tuned on another airframe is judged by its population table above
    where = f" on {s['model']}" if s.get("trim") else " on the report's CF2X" if s.get("population") else ""
    console.print(f"tuned no worse than default{where}: {verdict}   wall {s['wall_s']:.1f} s")
    console.print(f"wrote {s['version']} → {escape(str(s['path']))}  (use: --gains {s['version']})")


def register(root: typer.Typer) -> None:
    """Add ``cfrl tune`` to the root app."""
    root.command("tune")(tune)


@app.command("trim")
def trim_cmd(
    model: str = typer.Option(..., "--model", help="Calibrated model whose hover command sets the "
                              "feed-forward (see cfrl sim calibrate)."),
    gains: str = typer.Option("firmware", "--gains", help="Base gain set whose other gains are kept: "
                              "firmware, a version (v1, latest) or a file."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Write a gain set whose feed-forward holds the model's drone at its setpoint.

    The Mellinger commands massThrust · mass · g at hover; a drone whose rotors need another
    command sags (or climbs) until the position error makes up the rest.  From the model's
    hover command (its battery compensation, battery and thrust curve) this sets ctrlMel.mass
    to the airframe's mass (kg) and ctrlMel.massThrust to its counts per newton, records the
    PID's posCtlPid.thrustBase (pushed with the set), flies the helix on the model with the
    base set and the trimmed one, and writes policies/gains/vN.

    Example: cfrl gains trim --model nanobench-cf21-fwcal
    """
    from cfrl.services.gains_trim import trim_gains

    s = trim_gains(model, gains)
    if json_out:
        print_json(s)
        return
    ff = s["feed_forward"]
    console.print(kv_table(f"feed-forward from {s['model']}", {
        "hover command [PWM counts]": f"{ff['hover_command']:.1f}", "ctrlMel.mass [kg]": f"{ff['mass']:.4g}",
        "ctrlMel.massThrust [counts/N]": f"{ff['mass_thrust']:.1f}",
        "posCtlPid.thrustBase [counts]": str(ff["pid_thrust_base"])}))
    table = Table(title=f"helix on {escape(s['model'])} (its effects)")
    table.add_column("set")
    for a in "xyz":
        table.add_column(escape(f"RMSE {a} [mm]"), justify="right")
    for key, label in (("base", s["base"]), ("trimmed", f"{s['base']} + trim")):
        r = s["helix"][key]["rmse_m"]
        table.add_row(escape(label), *(_num(r[a], 1000.0, 2) for a in "xyz"))
    console.print(table)
    console.print(f"wrote {s['version']} → {escape(str(s['path']))}  (use: --gains {s['version']})")


@app.command("list")
def list_cmd(json_out: bool = typer.Option(False, "--json", help="Print one JSON object.")) -> None:
    """List the gain versions under policies/gains ($CFRL_POLICIES), each verified.

    Example: cfrl gains list --json
    """
    from cfrl.services.tune import list_gain_versions

    rows = list_gain_versions()
    if json_out:
        print_json({"versions": rows})
        return
    table = Table(title="gain versions")
    for col in ("version", "id", "config", "seed", "timesteps", "defaults", "created", "checks",
                "gains sha256"):
        table.add_column(col)
    for r in rows:
        if not r["valid"]:
            table.add_row(r["version"], "", f"[red]invalid:[/] {escape(r['error'])}", "", "", "", "", "", "")
            continue
        checks = {True: "pass", False: "FAIL", None: "—"}[r.get("checks_passed")]
        table.add_row(r["version"], digest(r["id"], 19), str(r["config"]), str(r["seed"]),
                      str(r["timesteps"]), str(r["defaults"]), str(r["created_utc"]), checks,
                      digest(r["gains_sha256"]))
    console.print(table)


@app.command("show")
def show_cmd(
    version: str = typer.Argument(..., help="v1, v2 …, latest, or a version folder."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Show one verified gain version: tuned gains beside their defaults, and its evaluation.

    Example: cfrl gains show v1
    """
    from cfrl.services.tune import show_gain_version

    s = show_gain_version(version)
    if json_out:
        print_json(s)
        return
    console.print(kv_table(f"gains {s['version']}", {
        "path": s["path"], "config": s["config"], "seed": s["seed"], "timesteps": s["timesteps"],
        "relative to": s["defaults"], "created": s["created_utc"], "id": s["id"],
        "gains sha256": s["gains_sha256"]}))
    table = Table(title="ctrlMel gains")
    table.add_column("gain")
    table.add_column("default", justify="right")
    table.add_column("tuned", justify="right")
    table.add_column("×", justify="right")
    for name, g in s["gains"].items():
        ratio = "—" if g["default"] == 0 else f"{g['value'] / g['default']:.2f}"
        table.add_row(f"ctrlMel.{name}", f"{g['default']:.6g}", f"{g['value']:.6g}", ratio)
    console.print(table)
    if s.get("helix_rmse_m") and s.get("step"):
        for t in _result_tables({**s, "version": s["version"]}):
            console.print(t)


def population_table(p: dict[str, Any]) -> Table:
    """The population evaluation of a gain set against the firmware defaults."""
    t = Table(title=f"helix across {p['members']} drones around {escape(p['model'])} "
                    f"({'randomized' if p['randomized'] else 'nominal'}, seed {p['seed']}): 3D RMSE "
                    + escape("[mm]"))
    for col in ("set", "median", "worst 10 %", "unstable"):
        t.add_column(col, justify="left" if col == "set" else "right")
    for key, label in (("set", escape(p["gains"])), ("defaults", "firmware defaults")):
        r = p[key]
        t.add_row(label, _num(r["median_rmse_3d_m"], 1000.0, 1), _num(r["worst10_rmse_3d_m"], 1000.0, 1),
                  f"{100 * r['unstable_fraction']:.0f} %")
    t.caption = (f"beats the defaults on {100 * p['beats_defaults_fraction']:.0f} % of the drones: "
                 + ("better across the population" if p["better_than_defaults"] else
                    "not better across the population (needs ≥ 90 %)"))
    if p.get("redrawn"):
        t.caption += f"; {p['redrawn']} draws that could not hover on full command were drawn again"
    if p.get("estimate_errors") == "real flights":
        t.caption += "; each drone flew a real flight's own logged estimate error"
    return t


@app.command("check")
def check_cmd(
    version: str = typer.Argument(..., help="v1, v2 …, latest, a named set or a gains file."),
    model: str = typer.Option("cf2x", "--model", help="The model the population is drawn around "
                                                      "(cf2x or a calibrated NAME)."),
    members: int = typer.Option(100, "--members", help="Drones in the population (the first is the "
                                                       "model itself)."),
    seed: int = typer.Option(0, "--seed", help="Population seed."),
    nominal: bool = typer.Option(False, "--nominal", help="Every drone the model itself (no spread)."),
    real_errors: bool = typer.Option(
        False, "--real-errors", help="Each drone flies a stretch of a real flight's own "
        "logged estimate error (position, velocity, attitude) instead of a drawn position wander: "
        "the shared flights', or --flight's."),
    flight: list[Path] = typer.Option(
        [], "--flight", help="With --real-errors: a NanoBench CSV (the lab's own flight, with its "
        "onboard estimate beside the motion-capture truth) to take the errors from instead of the "
        "shared flights (repeatable; drone i flies flight i mod the count)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Fly a gain set and the firmware defaults across a population around a model.

    Each drone (mass, thrust map, motor trim, lag, drag, battery drawn around the model) flies
    the report's helix with both sets; shown: median, worst 10 % and unstable fraction of the
    3D RMSE, and on how many drones the set beats the defaults.

    Example: cfrl gains check v3 --model nanobench-cf21-fwcal --real-errors
    Example: cfrl gains check v3 --model nanobench-cf21-fwcal --real-errors --flight lab_helix.csv
    """
    from cfrl.services.population import check_gains

    s = check_gains(version, model, members, seed, not nominal, real_errors, flight)
    if json_out:
        print_json(s)
        return
    console.print(population_table(s))
    for f in s.get("error_flights", []):
        console.print(f"estimate errors from {escape(f['file'])}  sha256 {f['sha256']}")
