"""``cfrl hover --policy vN``: fly a learned hover policy on a drone from the host at 50 Hz."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from cfrl.cli.connect_cmd import URI_HELP
from cfrl.cli.fly_cmd import LOG_HELP, LOG_PATH_HELP, OVERWRITE_HELP, fly_and_report, log_spec
from cfrl.cli.live_opt import LiveCommand, live_option, log_config_option
from cfrl.cli.render import console, kv_table, xyz_table


def hover(
    policy: str = typer.Option(..., "--policy", help="Hover policy: vN, latest, its id (sha256:…) or a "
                               "version folder."),
    target: tuple[float, float, float] | None = typer.Option(
        None, "--target", help="Hover point x y z, m (default: the policy's own target)."),
    duration: float = typer.Option(15.0, "--duration", help="Time the policy flies, s (a closed-loop "
                                   "policy from the floor needs about 10 s to arrive)."),
    deck: str = typer.Option("any", "--deck", help="Positioning deck the flight needs: flow, lighthouse, "
                             "or any (whichever the drone has; a bare sim:// has flow)."),
    gains: str | None = typer.Option(None, "--gains", help="Mellinger gain set under the policy "
                                     "(default: the one it was trained with)."),
    log: bool = typer.Option(False, "--log", help=LOG_HELP),
    log_path: Path | None = typer.Argument(None, help=LOG_PATH_HELP, show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    uri: str | None = typer.Option(None, "--uri", help=URI_HELP),
    live_port: int | None = live_option(),
    log_config: list[Path] | None = log_config_option(),
    model: str | None = typer.Option(None, "--model", help="The drone's airframe model (cf2x or a "
                                     "calibrated NAME); a sim:// drone's is known without it. A policy "
                                     "trained on another is refused unless --force."),
    check_model: str | None = typer.Option(None, "--check-model", help="Twin preflight: fly the policy "
                                           "on this model in the fast simulation first; refuse the flight "
                                           "(exit 5) if it misses there."),
    force: bool = typer.Option(False, "--force", help="Fly a policy on an airframe or gain set other "
                               "than the ones it was trained on."),
    tolerance: float = typer.Option(0.05, "--tolerance", help="Verdict: exit 7 after the flight when "
                                    "the drone ends farther than this from the target, m."),
    onboard: bool = typer.Option(False, "--onboard", help="A low-level policy (rates, pure-rl) flies "
                                 "itself as the drone's out-of-tree controller (an app from cfrl "
                                 "policies export --onboard): take-off, then no setpoint from here "
                                 "for --duration, then landing. On sim:// without app= the app is "
                                 "exported to a temporary folder and built for the twin."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Fly a hover policy: the actor runs here at its control rate on the drone's state
    estimate and gyro, sends position setpoints, and the drone lands at the end.

    The policy flies on the gain set it was trained on, and only on its own airframe model
    (--force to override). Exit 7 when the drone ends beyond --tolerance of the target.

    Example: cfrl hover --policy latest --target 0 0 1 --log
    Example: cfrl hover --policy v1 --model cf2x --check-model cf2x --uri radio://0/80/2M/E7E7E7E7E7

    Example: cfrl hover --policy v6 --onboard --uri 'sim://?app=app-v6'
    """
    from cfrl.services.hover_flight import hover as hover_job

    fly_and_report(
        lambda progress: hover_job(policy=policy, target=target, duration=duration, deck=deck, gains=gains,
                                   log=log_spec(log, log_path, overwrite), uri=uri, progress=progress,
                                   live=live_port, log_configs=log_config, tolerance=tolerance,
                                   force=force, model=model, check_model=check_model,
                                   onboard=onboard),
        live_port=live_port, json_out=json_out, render=_render)


def _render(s: dict) -> None:
    console.print(kv_table(f"hover {s['policy']} ({s['approach']}) to {tuple(s['target'])}", {
        "final distance [m]": s["final_distance_m"],
        "time to within 5 cm [s]": s["time_to_reach_s"] if s["time_to_reach_s"] is not None else "never",
        "actions": s["actions"],
        **({"setpoints streamed while onboard": s["setpoints_streamed_onboard"]}
           if s.get("onboard") else {}),
        **({"true final distance [m]": s["truth_final_distance_m"]} if "truth_final_distance_m" in s else {}),
    }))
    console.print(xyz_table("hold error (last 2 s)",
                            [("RMSE", s["rmse_m"]), ("max error", s["max_error_m"])]))
    for w in s.get("warnings", []):
        console.print(f"[yellow]warning:[/yellow] {escape(w)}")


def register(app: typer.Typer) -> None:
    """Add ``hover`` to the top-level app."""
    app.command("hover", cls=LiveCommand)(hover)
