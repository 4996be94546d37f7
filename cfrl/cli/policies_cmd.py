"""``cfrl policies …``: list and inspect stored versions (hover policies, gain sets)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from cfrl.cli.render import console, digest, err_console, print_json

app = typer.Typer(help="List and inspect stored policies and gain sets.", no_args_is_help=True)


@app.command("list")
def list_(
    kind: str | None = typer.Option(None, "--kind", help="hover or gains (default: both)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """List stored versions, each checked against its manifest's sha256 and its pin; exit 2
    after the listing when one fails.

    Example: cfrl policies list --kind hover
    """
    from cfrl.services.policies import failed_versions_error, list_policies_job

    s = list_policies_job(kind=kind)
    failed = failed_versions_error(s)
    if json_out:
        print_json(s)
        if failed:
            raise failed
        return
    t = Table(title=escape(f"versions under {s['root']}"))
    for col in ("kind", "version", "id", "approach", "config", "timesteps", "wall [s]", "converged",
                "final distance [cm]", "valid"):
        t.add_column(escape(col))  # the units' brackets are not markup
    for r in s["versions"]:
        finals = r.get("final_distance_m") or []
        t.add_row(r["kind"], r["version"], digest(r.get("id"), 19), str(r.get("approach") or ""),
                  str(r.get("config") or ""),
                  str(r.get("timesteps") or ""),
                  f"{r['wall_time_s']:.1f}" if r.get("wall_time_s") is not None else "",
                  {True: "yes", False: "no"}.get(r.get("converged"), ""),  # type: ignore[arg-type]
                  ", ".join(f"{100 * d:.1f}" for d in finals if d is not None),
                  "yes" if r["valid"] else f"[red]no[/]: {escape(r.get('error', ''))}")
    console.print(t)
    if failed:
        raise failed


@app.command("show")
def show(
    version: str = typer.Argument(..., help="vN, latest or a version folder."),
    kind: str = typer.Option("hover", "--kind", help="hover or gains."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Show one version's manifest after checking every file's sha256.

    Example: cfrl policies show v1
    """
    from cfrl.services.policies import show_policy_job

    s = show_policy_job(version, kind=kind)
    if json_out:
        print_json(s)
        return
    m = s["manifest"]
    t = Table(title=escape(f"{kind} {s['version']} ({s['path']}), verified"), show_header=False)
    t.add_column("key", style="bold")
    t.add_column("value")
    t.add_row("id", digest(s["id"], 19))
    for key in ("approach", "seed", "timesteps", "wall_time_s", "training_converged", "created_utc",
                "reproduce"):
        if key in m:
            t.add_row(key, str(m[key]))
    ev = m.get("evaluation") or {}
    if "converged" in ev:
        t.add_row("converged", str(ev["converged"]))
    for e in ev.get("episodes", []):
        t.add_row(f"from {e['start']}", f"final {100 * e['final_distance_m']:.1f} cm, "
                  f"reward/step {e['reward_per_step']:.4f}, reach {e['time_to_reach_s']} s")
    for rel, sha in sorted(m.get("files", {}).items()):
        t.add_row(escape(rel), digest(sha, 16))
    console.print(t)


@app.command("export")
def export(
    version: str = typer.Argument(..., help="vN, latest or a version id of a low-level hover policy."),
    onboard: Path = typer.Option(..., "--onboard", help="Write the firmware app into this folder."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Write over a non-empty folder."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Write an out-of-tree firmware controller app for a low-level hover policy (rates,
    pure-rl): the network, observation and action mapping in float32 C, the app around it
    and its Makefile, Kbuild and app-config.  The app is not built or flown here.

    Example: cfrl policies export v6 --onboard build/cfrl-v6
    """
    from cfrl.services.policies import export_onboard_job

    s = export_onboard_job(version, onboard, overwrite=overwrite)
    if json_out:
        print_json(s)
        return
    t = Table(title=escape(f"hover {s['version']} ({s['approach']}, {s['control_hz']:g} Hz) "
                           f"exported to {s['dir']}"))
    for col in ("file", "bytes", "sha256"):
        t.add_column(col)
    for f in s["files"]:
        t.add_row(escape(f["path"]), str(f["bytes"]), digest(f["sha256"], 16))
    console.print(t)


@app.command("reproduce")
def reproduce(
    version: str = typer.Argument(..., help="vN, latest or a version id."),
    kind: str = typer.Option("hover", "--kind", help="hover or gains."),
    tolerance_m: float = typer.Option(0.005, "--tolerance-m",
                                      help="How far each evaluation distance (final distance, helix "
                                           "RMSE) may move when the bytes differ, m."),
    keep: Path | None = typer.Option(None, "--keep", help="Copy the remade version folder here "
                                     "(a new folder); by default it is deleted."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Retrain a stored version from its manifest's recipe and compare: identical bytes, or the
    evaluation within the tolerance with the first difference named; exit 8 when neither.

    The recipe runs as a user would run it, in a fresh process on a scratch copy of the
    calibrated models and gain sets; policies/ is never written.  The verdict lists what differs
    between the software that made the version and this one (commit, packages, CPU features,
    threads).  A closed-loop hover or a tune takes seconds to minutes; a low-level policy's
    recipe can take many minutes.

    Example: cfrl policies reproduce v1 --kind gains
    """
    from cfrl.errors import NotReproduced
    from cfrl.services.reproduce import reproduce as reproduce_job

    def announce(r: object) -> None:
        if not json_out:
            err_console.print(f"remaking {kind} {version}: {r.line}", highlight=False, markup=False)  # type: ignore[attr-defined]

    try:
        s = reproduce_job(version, kind=kind, tolerance_m=tolerance_m, keep=keep, on_recipe=announce)
    except NotReproduced as exc:
        if exc.summary is not None:
            _render_reproduce(exc.summary, json_out)
        raise
    _render_reproduce(s, json_out)


def _render_reproduce(s: dict, json_out: bool) -> None:
    if json_out:
        print_json(s)
        return
    t = Table(title=escape(f"{s['kind']} {s['version']} remade: {s['verdict']}"))
    for col in ("figure", "stored", "remade", "tolerance", "within"):
        t.add_column(escape(col))
    for row in s["quality"]:
        t.add_row(escape(row["figure"]), *(f"{row[k]:.4g}" if row[k] is not None else "-"
                                           for k in ("stored", "remade", "tolerance")),
                  "yes" if row["within"] else "[red]no[/]")
    console.print(t)
    console.print(f"{escape(s['primary'])}: " + ("the same bytes" if s["bytes_equal"] else
                                                  f"differs, first at {escape(s['first_difference'])}"))
    if s.get("wall_cap_s") is not None:
        console.print(f"the recipe stops at --max-wall-s {s['wall_cap_s']:g}: where it stops depends on "
                      "the host's speed, so its bytes remake only on a host as fast as the maker's",
                      highlight=False, markup=False)
    pins = {k: v for k, v in (s.get("maths_dispatch") or {}).items() if v is not None}
    console.print("remade with the maths dispatch it was made with: "
                  + (", ".join(f"{k}={v}" for k, v in pins.items()) if pins else "unpinned"),
                  highlight=False, markup=False)
    changed = s.get("config_differences") or []
    if changed:
        console.print(f"the recipe's settings changed since it was made ({len(changed)}):")
        for line in changed[:12]:
            console.print(f"  {escape(line)}", highlight=False)
    for line in s["software_differences"]:
        console.print(f"  {escape(line)}", highlight=False)
