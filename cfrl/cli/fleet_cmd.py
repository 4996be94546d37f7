"""``cfrl fleet …``: every enabled drone of a fleet file (crazyswarm2's crazyflies.yaml)."""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from cfrl.cli.params_cmd import GAINSET_HELP
from cfrl.cli.render import console, err_console, print_json
from cfrl.errors import LinkError

app = typer.Typer(help="Many Crazyflies at once, from a fleet file: status and gain pushes.",
                  no_args_is_help=True)
params_app = typer.Typer(help="Push one gain set to every drone of the fleet, all or none.",
                         no_args_is_help=True)
app.add_typer(params_app, name="params")

FLEET_HELP = ("Fleet file: crazyswarm2's crazyflies.yaml as it is (robots: with uri, enabled, "
              "initial_position, type) or cfrl's form (drones: a list of name, uri, initial_position).")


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
