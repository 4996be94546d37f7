"""``cfrl fleet …``: every enabled drone of a fleet file (crazyswarm2's crazyflies.yaml)."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from cfrl.cli.live_opt import DEFAULT_LIVE_PORT, LiveCommand, announce_live
from cfrl.cli.params_cmd import GAINSET_HELP
from cfrl.cli.render import console, err_console, print_json
from cfrl.errors import LinkError
from cfrl.services.verdict import HELIX_MAX_RMSE_M

app = typer.Typer(help="Many Crazyflies at once, from a fleet file: status, gain pushes, flights, "
                  "landing.", no_args_is_help=True)
params_app = typer.Typer(help="Push one gain set to every drone of the fleet, all or none.",
                         no_args_is_help=True)
app.add_typer(params_app, name="params")
fly_app = typer.Typer(help="Fly every drone of the fleet at once, started together.", no_args_is_help=True)
app.add_typer(fly_app, name="fly")

FLEET_HELP = ("Fleet file: crazyswarm2's crazyflies.yaml as it is (robots: with uri, enabled, "
              "initial_position, type) or cfrl's form (drones: a list of name, uri, initial_position).")


FLEET_LIVE_HELP = (f"Stream every drone to Foxglove while the fleet flies: one WebSocket server on "
                   f"PORT (default {DEFAULT_LIVE_PORT}) with each drone's channels under its prefix "
                   "(/cf1/pose, /cf1/tf, …) and its own body frame, so one 3D panel shows the whole "
                   "fleet; in Foxglove, open connection ws://127.0.0.1:PORT.")


def _num(v: object, fmt: str) -> str:
    return format(v, fmt) if isinstance(v, int | float) else "—"


@app.command("status")
def status(
    fleet: Path = typer.Option(..., "--fleet", help=FLEET_HELP),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Connect to every enabled drone at once (one link each) and show a row per drone: link,
    self test, battery, decks, controller and the gain set on board (a gains version, a named
    set or unknown).  Exits 4 after the table when a drone cannot be reached.

    Example: cfrl fleet status --fleet crazyflies.yaml
    """
    from cfrl.services.fleet import fleet_status

    with err_console.status("connecting to the fleet…", spinner="dots") if not json_out else nullcontext():
        s = fleet_status(fleet)
    if json_out:
        print_json(s)
    else:
        t = Table(title=escape(f"fleet {s['fleet']} ({s['form']} form)"))
        for col in ("drone", "uri", "link", "self test", "battery [V]", "decks", "controller", "gains"):
            t.add_column(col)
        for r in s["drones"]:
            if not r["ok"]:
                t.add_row(escape(r["name"]), escape(r["uri"]), "[red]down[/]", "—", "—", "—", "—",
                          escape(r["error"]))
                continue
            st = r.get("selftest_passed")
            selftest = "—" if st is None else ("passed" if st else "[red]FAILED[/]")
            t.add_row(escape(r["name"]), escape(r["uri"]), f"{1000 * r['connect_s']:.0f} ms", selftest,
                      _num(r["battery_v"], ".2f"), escape(", ".join(r["decks"]) or "none"),
                      escape(str(r["controller"])), escape(r["gains"]))
        console.print(t)
        if s["disabled"]:
            console.print(f"disabled in the file: {escape(', '.join(s['disabled']))}")
    down = [r["name"] for r in s["drones"] if not r["ok"]]
    if down:
        raise LinkError(f"{len(down)} of {len(s['drones'])} drones unreachable: {', '.join(down)}")


@params_app.command("push")
def push(
    gainset: str = typer.Argument(..., help=GAINSET_HELP),
    fleet: Path = typer.Option(..., "--fleet", help=FLEET_HELP),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Push one gain set to every enabled drone: validated once, every drone connected first
    (nothing is written if one cannot be reached), written and read back on all of them at
    once; if any drone fails, every drone that took the set gets its previous values back and
    the command exits non-zero naming it.  RAM only (no --persist yet).

    Example: cfrl fleet params push v1 --fleet crazyflies.yaml
    """
    from cfrl.services.fleet import fleet_push

    s = fleet_push(gainset, fleet)
    if json_out:
        print_json(s)
        return
    t = Table(title=escape(f"{s['gains']} pushed to {len(s['drones'])} drones"))
    for col in ("drone", "uri", "changed", "verified"):
        t.add_column(col)
    for d in s["drones"]:
        t.add_row(escape(d["name"]), escape(d["uri"]), str(d["changed"]), "yes" if d["verified"] else "no")
    console.print(t)


DECK_HELP = ("Positioning deck every drone needs: lighthouse (world-frame estimate: each drone's "
             "trajectory is moved onto its initial_position) or flow (relative estimate from 0,0 at "
             "take-off: each trajectory is flown unshifted, about the drone's own take-off point).")
GAINS_HELP = ("Push and verify this gain set on every drone first (v1, latest, firmware, a file); "
              "default: each drone flies its current gains.")
MIN_SEP_HELP = ("Minimum separation, m, centre to centre. Before any drone takes off: refused (exit 5, "
                "naming the pair) when two drones stand closer, would fly their trajectories (started "
                "together) closer, or one's climb or landing would pass closer to where another waits "
                "(standing, holding its start or end). In flight, a guard: when two drones' estimates "
                "(in the world frame, one of them airborne) come closer, every drone lands and the "
                "command exits 6 naming the pair. Default 0.251: twice the CF2X's rotor-tip-to-tip "
                "span, 2·(arm 0.0397 + prop radius 0.0231) m (cfrl.model). 0 turns both off.")
ON_ABORT_HELP = ("When one drone fails (safety abort, link lost, preflight, flight error): land every "
                 "drone (land), or let the others fly on (continue). Ctrl-C and the separation guard "
                 "always land all.")
SETPOINTS_HELP = "How references are streamed: shaped, position or full_state (as cfrl fly)."
OVERWRITE_HELP = "Replace the --log file if it exists (default: an existing log is refused)."
LOG_PATH_HELP = "Where --log writes (a .mcap file; after --log)."


def _log_help(what: str) -> str:
    return (f"One MCAP for the whole fleet flight, flight_logs/UTCTIME-fleet-fly-{what}.mcap (or "
            "LOG_PATH): each drone's channels under its own prefix (/cf1/pose, …; the fleet file's "
            "name made topic-safe), its metadata as cfrl.flight/NAME and cfrl.result/NAME, the fleet "
            "file attached. Read one drone with cfrl logs info LOG --drone NAME or cfrl compare-logs "
            "A B --drone NAME.")


@fly_app.command("helix", cls=LiveCommand)
def fly_helix(
    fleet: Path = typer.Option(..., "--fleet", help=FLEET_HELP),
    deck: str = typer.Option("lighthouse", "--deck", help=DECK_HELP),
    height: float = typer.Option(0.5, help="Rise of the helix, m."),
    radius: float = typer.Option(0.3, help="Radius, m."),
    turns: float = typer.Option(1.0, help="Number of turns."),
    speed: float | None = typer.Option(None, help="Constant speed along the path, m/s "
                                       "(default: the path in 10 s)."),
    duration: float | None = typer.Option(None, help="Time along the helix, s (instead of --speed)."),
    z0: float = typer.Option(0.5, "--z0", help="Altitude of the start of the helix, m."),
    gains: str | None = typer.Option(None, "--gains", help=GAINS_HELP),
    min_separation: float | None = typer.Option(None, "--min-separation", help=MIN_SEP_HELP),
    on_abort: str = typer.Option("land", "--on-abort", help=ON_ABORT_HELP),
    log: bool = typer.Option(False, "--log", help=_log_help("helix")),
    log_path: Path | None = typer.Argument(None, help=LOG_PATH_HELP, show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    setpoints: str = typer.Option("shaped", "--setpoints", help=SETPOINTS_HELP),
    max_rmse: float = typer.Option(HELIX_MAX_RMSE_M, "--max-rmse", help="Verdict per drone: it fails "
                                   "when its tracking RMSE on any axis is above this, m (exit 7; "
                                   "default: a third of the 0.3 m radius, as cfrl fly helix)."),
    uploaded: bool = typer.Option(False, "--uploaded", help="Each drone flies its helix from its own "
                                  "trajectory memory on its own clock, as cfrl fly helix --uploaded "
                                  "(nothing streamed; --setpoints does not apply)."),
    live_port: int | None = typer.Option(None, "--live", help=FLEET_LIVE_HELP, metavar="[PORT]",
                                         show_default=False, min=1, max=65535),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Every enabled drone flies the helix where it stands, all started together.

    Each drone has its own link, preflight, take-off and landing (cfrl fly helix's flight, one
    thread per drone). After its take-off climb each drone holds the helix's start until every
    drone is there; then all start at one host instant: a shared start time, not a broadcast
    command (each drone takes its own streamed setpoints; the start skew is reported). Each
    drone is judged on its own clock as cfrl fly helix judges one. If a drone fails, or on
    Ctrl-C, every other drone lands (--on-abort). Before any drone takes off, plans closer than
    --min-separation are refused (exit 5). Exit 0 when every drone passed; otherwise, after the
    table, one line naming the drones that failed and the worst drone's exit code (6 for the
    separation guard and Ctrl-C). With --uploaded each drone's helix is written to its trajectory
    memory first; the drones wait at the start on their own planners and each is sent its start
    command at the shared instant, then flies on its own clock (a fleet served on too few cores
    runs every drone's clock late: streamed, that shows in the tracking; uploaded, it does not).

    Example: cfrl fleet fly helix --fleet crazyflies.yaml --duration 5 --log
    """
    from cfrl.cli.fly_cmd import live, log_spec
    from cfrl.services.fleet_flight import fleet_fly_helix, raise_if_fleet_failed

    spec = log_spec(log, log_path, overwrite)
    announce_live(live_port, json_out)
    with live(not json_out) as progress:
        s = fleet_fly_helix(fleet, deck=deck, height=height, radius=radius, turns=turns, speed=speed,
                            duration=duration, z0=z0, gains=gains,
                            log=spec,
                            min_separation=min_separation, on_abort=on_abort, setpoints=setpoints,
                            max_rmse=max_rmse, progress=progress, live=live_port, uploaded=uploaded)
    if json_out:
        print_json(s)
    else:
        _render_fleet(s, "fleet helix", tuple(
            (f"RMSE {a} [m]", lambda r, a=a: f"{r['rmse_m'][a]:.4f}") for a in "xyz"))
    raise_if_fleet_failed(s)


@fly_app.command("step", cls=LiveCommand)
def fly_step(
    fleet: Path = typer.Option(..., "--fleet", help=FLEET_HELP),
    axis: str = typer.Option("z", help="Axis of the step: x, y or z (the same for every drone)."),
    size: float = typer.Option(0.5, help="Step size, m."),
    deck: str = typer.Option("lighthouse", "--deck", help=DECK_HELP),
    z0: float = typer.Option(0.5, "--z0", help="Hover altitude before the step, m."),
    settle: float = typer.Option(2.0, help="Hover time before the step, s."),
    duration: float = typer.Option(4.0, help="Time judged after the step, s."),
    gains: str | None = typer.Option(None, "--gains", help=GAINS_HELP),
    min_separation: float | None = typer.Option(None, "--min-separation", help=MIN_SEP_HELP),
    on_abort: str = typer.Option("land", "--on-abort", help=ON_ABORT_HELP),
    log: bool = typer.Option(False, "--log", help=_log_help("step")),
    log_path: Path | None = typer.Argument(None, help=LOG_PATH_HELP, show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    setpoints: str = typer.Option("shaped", "--setpoints", help=SETPOINTS_HELP),
    max_rmse: float | None = typer.Option(None, "--max-rmse", help="Verdict per drone: it also fails "
                                          "when its RMSE against its step reference on any axis is "
                                          "above this, m (exit 7)."),
    live_port: int | None = typer.Option(None, "--live", help=FLEET_LIVE_HELP, metavar="[PORT]",
                                         show_default=False, min=1, max=65535),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Every enabled drone flies the report's step test where it stands, all stepping together.

    As cfrl fly step, moved to each drone's place: hover at --z0 for --settle s, then a step of
    --size m along --axis. The drones take off on their own links, hold the step's start until
    every drone is there, and start together (so they step at one instant; the start skew is
    reported). Each drone is judged on its own clock: rise time, settling time, overshoot, peak,
    and the RMSE against its step reference; it fails (exit 7) as cfrl fly step does, when it
    never reached 90 % of its step or ended more than 10 % of it (at least 2 cm) away. Separation, --on-abort,
    the guard, --log and the other exit codes are cfrl fleet fly helix's.

    Example: cfrl fleet fly step --fleet crazyflies.yaml --axis z --size 0.3 --log
    """
    from cfrl.cli.fly_cmd import live, log_spec
    from cfrl.services.fleet_flight import fleet_fly_step, raise_if_fleet_failed

    spec = log_spec(log, log_path, overwrite)
    announce_live(live_port, json_out)
    with live(not json_out) as progress:
        s = fleet_fly_step(fleet, axis=axis, size=size, deck=deck, z0=z0, settle_s=settle,
                           duration=duration, gains=gains, log=spec, min_separation=min_separation,
                           on_abort=on_abort, setpoints=setpoints, max_rmse=max_rmse,
                           progress=progress, live=live_port)
    if json_out:
        print_json(s)
    else:
        _render_fleet(s, f"fleet step {size:+g} m along {axis}", (
            ("rise [s]", lambda r: _num(r["rise_time_s"], ".3f")),
            ("settling [s]", lambda r: _num(r["settling_time_s"], ".3f")),
            ("overshoot [%]", lambda r: _num(100 * r["overshoot"], ".1f")),
            ("final error [cm]", lambda r: _num(100 * r["final_error_m"], "+.1f")),
            ("RMSE x/y/z [m]", lambda r: "/".join(f"{r['rmse_m'][a]:.4f}" for a in "xyz"))))
    raise_if_fleet_failed(s)


@app.command("hover", cls=LiveCommand)
def hover(
    fleet: Path = typer.Option(..., "--fleet", help=FLEET_HELP),
    policy: str = typer.Option(..., "--policy", help="Hover policy: vN, latest, its id (sha256:…) or a "
                               "version folder (a position-delta one, as cfrl hover flies)."),
    target: tuple[float, float, float] | None = typer.Option(
        None, "--target", help="Hover point x y z, m, moved by each drone's initial_position "
        "(default: the policy's own target)."),
    duration: float = typer.Option(15.0, "--duration", help="Time the policy flies, s (a closed-loop "
                                   "policy from the floor needs about 10 s to arrive)."),
    deck: str = typer.Option("lighthouse", "--deck", help=DECK_HELP),
    gains: str | None = typer.Option(None, "--gains", help="Mellinger gain set under the policy on "
                                     "every drone (default: the one it was trained with)."),
    min_separation: float | None = typer.Option(None, "--min-separation", help=MIN_SEP_HELP),
    on_abort: str = typer.Option("land", "--on-abort", help=ON_ABORT_HELP),
    log: bool = typer.Option(False, "--log", help=_log_help("hover").replace("fleet-fly-hover",
                                                                             "fleet-hover")),
    log_path: Path | None = typer.Argument(None, help=LOG_PATH_HELP, show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    force: bool = typer.Option(False, "--force", help="Fly a policy on an airframe or gain set other "
                               "than the ones it was trained on."),
    tolerance: float = typer.Option(0.05, "--tolerance", help="Verdict per drone: it fails (exit 7) "
                                    "when it ends farther than this from its target, m."),
    live_port: int | None = typer.Option(None, "--live", help=FLEET_LIVE_HELP, metavar="[PORT]",
                                         show_default=False, min=1, max=65535),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Every enabled drone flies a stored hover policy to its target, all started together.

    As cfrl hover, with each drone's target moved by its initial_position. The policy lifts each
    drone itself, so the drones wait on the floor, linked and through their preflights, until
    all are ready; then all start their policies at one host instant. Each drone is judged on
    its own clock: final distance, time to come within 5 cm, verdict with --tolerance.
    Separation, --on-abort, the guard, --log and the exit codes are cfrl fleet fly helix's.

    Example: cfrl fleet hover --fleet crazyflies.yaml --policy v1 --duration 12 --log
    """
    from cfrl.cli.fly_cmd import live, log_spec
    from cfrl.services.fleet_engine import raise_if_fleet_failed
    from cfrl.services.fleet_hover import fleet_hover

    spec = log_spec(log, log_path, overwrite)
    announce_live(live_port, json_out)
    with live(not json_out) as progress:
        s = fleet_hover(fleet, policy=policy, target=target, duration=duration, deck=deck, gains=gains,
                        log=spec, min_separation=min_separation, on_abort=on_abort,
                        tolerance=tolerance, force=force, progress=progress, live=live_port)
    if json_out:
        print_json(s)
    else:
        for w in s.get("warnings", []):
            err_console.print(f"[yellow]warning:[/] {escape(w)}", highlight=False)
        _render_fleet(s, f"fleet hover {s['policy']}", (
            ("target", lambda r: " ".join(f"{v:+.2f}" for v in r["target"])),
            ("final distance [m]", lambda r: _num(r["final_distance_m"], ".3f")),
            ("reached [s]", lambda r: _num(r["time_to_reach_s"], ".2f"))))
    raise_if_fleet_failed(s)


Column = tuple[str, Callable[[dict], str]]


def _verdict(r: dict) -> str:
    if r.get("verdict"):
        return "passed" if r["ok"] else f"[red]FAILED[/] {escape(r.get('error', ''))}"
    return "flown" if r["ok"] else f"[red]FAILED[/] {escape(r.get('error', ''))}"


def _render_fleet(s: dict, title: str, columns: tuple[Column, ...]) -> None:
    t = Table(title=escape(f"{title}, {s['deck']} deck ({s['fleet']})"))
    for col in ("drone", *(c for c, _ in columns), "start [ms]", "verdict"):
        t.add_column(col, justify="right" if "[" in col else "left")
    for r in s["drones"]:
        if "rmse_m" in r:
            off = r.get("start_offset_s")
            t.add_row(escape(r["name"]), *(f(r) for _, f in columns),
                      _num(None if off is None else 1000 * off, "+.1f"), _verdict(r))
        else:
            what = "stopped with the fleet" if r.get("aborted_by_fleet") else "[red]FAILED[/]"
            t.add_row(escape(r["name"]), *("—" for _ in columns), "—",
                      f"{what}: {escape(r.get('error', ''))}")
    console.print(t)
    skew = s.get("start_skew_s")
    closest = s.get("closest_m")
    console.print("start skew: " + ("—" if skew is None else f"{1000 * skew:.1f} ms")
                  + "   closest approach (estimates): "
                  + ("—" if closest is None
                     else f"{closest:.3f} m ({escape(' and '.join(s['closest_pair']))})")
                  + f"   min separation: {s['min_separation_m']:g} m")
    if s.get("log"):
        console.print(f"log: {escape(s['log'])}" + (" (drones: "
                      + escape(", ".join(r["log_drone"] for r in s["drones"])) + ")"))
    if s.get("log_error"):
        err_console.print(f"[yellow]warning:[/] {escape(s['log_error'])}", highlight=False)


@app.command("land")
def land(
    fleet: Path = typer.Option(..., "--fleet", help=FLEET_HELP),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Land every enabled drone that is flying, all at once: the high-level commander's land,
    wait until down, then motors off. A drone that cannot be reached is named (exit 4 after
    the table); the others still land.

    Example: cfrl fleet land --fleet crazyflies.yaml
    """
    from cfrl.services.fleet_land import fleet_land, raise_if_land_failed

    with err_console.status("landing the fleet…", spinner="dots") if not json_out else nullcontext():
        s = fleet_land(fleet)
    if json_out:
        print_json(s)
    else:
        t = Table(title=escape(f"fleet land ({s['fleet']})"))
        for col in ("drone", "uri", "before", "outcome"):
            t.add_column(col)
        for r in s["drones"]:
            if not r["ok"]:
                t.add_row(escape(r["name"]), escape(r["uri"]), "—",
                          f"[red]not landed[/]: {escape(r['error'])}")
                continue
            before = f"{r['z_before_m']:.2f} m" + (" flying" if r["was_flying"] else "")
            t.add_row(escape(r["name"]), escape(r["uri"]), before, escape(r["outcome"]))
        console.print(t)
    raise_if_land_failed(s)
