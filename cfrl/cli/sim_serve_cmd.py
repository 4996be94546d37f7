"""``cfrl sim serve``: a simulated Crazyflie for any cflib program at ``udp://HOST:PORT``."""

from __future__ import annotations

import signal
import threading
from pathlib import Path

import typer

from cfrl.cli.live_opt import live_option, print_live
from cfrl.cli.render import console, err_console, print_json
from cfrl.errors import ConfigError


def _wind(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise ConfigError(f"--wind {text!r}: give fx,fy,fz in newtons") from None
    if len(parts) != 3:
        raise ConfigError(f"--wind {text!r}: give fx,fy,fz in newtons")
    return parts  # type: ignore[return-value]


FAST_EXIT: list[bool] = []
"""Non-empty once a server has stopped and printed its summary: the program entry point may
then end the process at once (:func:`cfrl.cli.main.main`)."""


def _print_one(summary: dict) -> None:
    rt = summary["realtime"]
    console.print(f"stopped after {summary['served_s']:.1f} s "
                  f"({summary['datagrams_in']} datagrams in, {summary['datagrams_out']} out); "
                  f"drone clock: {rt['late_ms']} ms late (at most {rt['late_ms_max']} ms "
                  f"behind), {rt['skipped_ms']} ms skipped, {rt['errors']} firmware errors",
                  highlight=False)
    for line in summary["last_errors"]:
        err_console.print(f"firmware error: {line}", highlight=False, markup=False)


def _print_fleet(summary: dict) -> None:
    from rich.table import Table

    table = Table("drone", "uri", "late ms", "max behind ms", "skipped ms", "errors",
                  "datagrams in/out", title=f"stopped after {summary['served_s']:.1f} s")
    for d in summary["drones"]:
        rt = d["realtime"]
        table.add_row(d["name"], d["uri"], str(rt["late_ms"]), str(rt["late_ms_max"]),
                      str(rt["skipped_ms"]), str(rt["errors"]),
                      f"{d['datagrams_in']}/{d['datagrams_out']}")
    console.print(table)
    c = summary["closest"]
    if c["distance_m"] is None:
        console.print("closest approach: none seen", highlight=False)
    else:
        console.print(f"closest approach: {c['distance_m']:.3f} m between {c['pair'][0]} and "
                      f"{c['pair'][1]} ({c['world_s']:.1f} s after the start)", highlight=False)
    for d in summary["drones"]:
        for line in d["last_errors"]:
            err_console.print(f"firmware error ({d['name']}): {line}", highlight=False, markup=False)


def serve(
    host: str = typer.Option("127.0.0.1", "--host", help="Address to bind."),
    port: int = typer.Option(19850, "--port", help="UDP port (cflib scans 19850-19859)."),
    deck: str = typer.Option("flow", "--deck", help="Positioning deck: flow, lighthouse or none."),
    loss: float = typer.Option(0.0, "--loss", help="Fraction of streamed packets lost each way."),
    latency_ms: float = typer.Option(0.0, "--latency-ms", help="One-way delay added, ms."),
    drop_after_s: float | None = typer.Option(None, "--drop-after-s",
                                              help="Each client's link goes silent after this, s."),
    vbat: float = typer.Option(4.1, "--vbat", help="Initial battery voltage, V."),
    seed: int = typer.Option(0, "--seed", help="Seed of every noise source."),
    backend: str = typer.Option("pybullet", "--backend", help="Physics: pybullet or numpy."),
    eeprom: Path | None = typer.Option(None, "--eeprom",
                                       help="Persistent-parameter file (default "
                                            "$CFRL_SIM_EEPROM or .cfrl/sim_eeprom.json)."),
    wind: str = typer.Option("0,0,0", "--wind", help="Constant world-frame force fx,fy,fz, N."),
    model: str = typer.Option("cf2x", "--model",
                              help="Airframe: cf2x or a calibrated model under policies/models."),
    app: Path | None = typer.Option(None, "--app", help="An onboard app folder (cfrl policies export "
                                    "VERSION --onboard DIR): built with the host's C compiler and run "
                                    "as the drone's out-of-tree controller (stabilizer.controller 6)."),
    drones: int = typer.Option(1, "--drones", help="Drones to serve, one UDP port each "
                                                   "(PORT, PORT+1, ...), in one shared world."),
    spacing: float = typer.Option(1.0, "--spacing", help="Distance between the drones' start "
                                  "positions on the floor grid, m (default 1: the fleet flights' "
                                  "0.3 m helix then passes their pre-flight separation check)."),
    fleet_file: Path | None = typer.Option(None, "--fleet-file",
                                           help="Write crazyswarm2's crazyflies.yaml listing the "
                                                "served drones here."),
    clock: str = typer.Option("threads", "--clock", help="With --drones: threads (a clock thread "
                                                         "each, as one drone) or shared (one ticks all)."),
    processes: int = typer.Option(1, "--processes", help="With --drones: serve them from this "
                                                         "many worker processes (one core each)."),
    duration: float | None = typer.Option(None, "--duration",
                                          help="Stop after this many seconds (default: Ctrl-C)."),
    live_port: int | None = live_option(),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object when stopped."),
) -> None:
    """Serve one simulated Crazyflie over UDP until Ctrl-C (it stays powered across client
    connections); any cflib program reaches it at udp://HOST:PORT.  With --drones N, N of
    them at udp://HOST:PORT ... PORT+N-1, each its own EEPROM file, on a floor grid --spacing
    apart (--live streams them all, each under its prefix /cf1/…, /cf2/…).

    Example: cfrl sim serve --deck lighthouse   then   CFLIB_URI=udp://127.0.0.1:19850 python basicparam.py

    Example: cfrl sim serve --drones 3 --fleet-file crazyflies.yaml   then
    cfrl fleet status --fleet crazyflies.yaml
    """
    from cfrl.services.live_view import sim_live
    from cfrl.services.sim_serve import serve_sim

    wind_n = _wind(wind)
    if processes > 1 and live_port is not None:
        raise ConfigError("--live streams a drone of this process: serve with --processes 1")
    stop = threading.Event()
    # a terminated server stops cleanly, as on Ctrl-C (signals reach the main thread only)
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set()) if in_main else None

    def ready(server: object) -> None:
        attach_live(server)
        print_live(live_port, json_out)  # once the server and the view are both up
        for warning in server.warnings:  # type: ignore[attr-defined]
            err_console.print(f"warning: {warning}", highlight=False, markup=False)
        if json_out:
            return
        if drones == 1:
            console.print(f"serving a simulated Crazyflie ({deck} deck) at "
                          f"[bold]{server.uri}[/] - Ctrl-C to stop", highlight=False)  # type: ignore[attr-defined]
        else:
            uris = [d.uri for d in server.drones]  # type: ignore[attr-defined]
            console.print(f"serving {drones} simulated Crazyflies ({deck} deck, {spacing:g} m apart) "
                          f"at [bold]{uris[0]}[/] ... [bold]{uris[-1]}[/] - Ctrl-C to stop",
                          highlight=False)
        if fleet_file is not None:
            console.print(f"fleet file: {fleet_file}", highlight=False, markup=False)

    try:
        with sim_live(live_port) as attach_live:
            summary = serve_sim(host=host, port=port, duration_s=duration, stop=stop, on_ready=ready,
                                deck=deck, loss=loss, latency_ms=latency_ms, drop_after_s=drop_after_s,
                                vbat=vbat, seed=seed, backend=backend, eeprom=eeprom, wind=wind_n,
                                model=model, app=app, drones=drones, spacing=spacing, fleet_file=fleet_file,
                                clock=clock, processes=processes)
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)
    if json_out:
        print_json(summary)
    elif drones == 1:
        _print_one(summary)
    else:
        _print_fleet(summary)
    FAST_EXIT.append(True)
