"""How many simulated Crazyflies one ``cfrl sim serve --drones N`` keeps in real time, flying together.

For each N (default 1, 2, 4, 8) it starts ``cfrl sim serve --drones N --port 0 --fleet-file F
--json`` as a subprocess, as a lab would, reads the fleet file it writes, connects every drone
with cflib (one ``SyncCrazyflie`` each, in parallel threads, a shared TOC cache), then flies them
together: each thread waits at one barrier and sends the high-level commander's take-off to
0.5 m in 2 s, hovers ``--hover`` s, lands in 2 s.  Per drone it records:

- ``late_ms`` and ``skipped_ms``, from the server's stop summary (the drone's own count of the
  onboard milliseconds that ran more than 10 ms behind the wall clock, and of those never
  simulated), and ``late_fraction`` = (late + skipped ms) over the ms served;
- the start skew: when each drone began to rise (its ``stateEstimate.z`` 2 cm above where it
  stood), on its own onboard clock (the log packets' timestamps), mapped to host time by the
  least (host arrival − onboard time) over its samples; the skew is the spread of those instants
  over the drones (what the drones did, not when the host sent);
- the link round trip: the median and worst of 20 parameter reads (request → value), before the
  take-off;
- the hover height (mean ``stateEstimate.z`` over the last 2 s of the hover);
- the server's CPU seconds (``/proc``, its workers included, read just before it is stopped)
  per second served, and (N > 1, whose summary gives
  each drone's onboard ms) per simulated drone-millisecond.

Each fleet is served three ways side by side: every drone on its own clock thread
(``--clock threads``), all on one (``--clock shared``), and split over 2 worker processes
(``--processes 2``, the threads clock in each).

and, in this process, what a drone's report to the shared world costs per physics step
(:meth:`cfrl.sim.world.Member.update` among N members, µs: the price the world adds to each
~0.25 ms firmware tick).  Per N the world's closest approach (from the summary; the drones
stand ``--spacing`` apart on the floor, so it is at most that) and whether every drone stayed
within 1 % late.  It prints
the figures and the largest N whose every drone did, and writes
``bench/results/fleet_scale.json`` (``bench/results_io.py``).

    PYTHONPATH=. .venv/bin/python bench/fleet_scale.py [--drones 1 2 4 8] [--hover 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cflib.crtp  # noqa: E402
from cflib.crazyflie import Crazyflie  # noqa: E402
from cflib.crazyflie.log import LogConfig  # noqa: E402
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie  # noqa: E402
from results_io import write_result  # noqa: E402

from cfrl.fleet.fleetfile import load_fleet  # noqa: E402

LATE_LIMIT = 0.01
"""A drone keeps real time when at most this fraction of its served ms ran late."""
RISE_M = 0.02
ROUND_TRIPS = 20


def _stat(pid: int) -> list[str] | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _cpu_s(pid: int) -> float | None:
    """User + system CPU seconds so far of process ``pid`` and its children (its serving
    workers, spawned ones among them) (Linux ``/proc``)."""
    own = _stat(pid)
    if own is None:
        return None
    pids = [pid] + [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()
                    and (st := _stat(int(p.name))) is not None and int(st[1]) == pid]
    ticks = 0
    for p in pids:
        st = _stat(p)
        if st is not None:
            ticks += int(st[11]) + int(st[12])
    return ticks / os.sysconf("SC_CLK_TCK")


class Flyer:
    """One drone's connection, log samples and measurements (run on its own thread)."""

    def __init__(self, uri: str, cache: str) -> None:
        self.uri = uri
        self.cache = cache
        self.samples: list[tuple[float, int, float]] = []
        """(host s, onboard ms, stateEstimate.z m) of each log packet."""
        self.round_trips_s: list[float] = []
        self.error: str | None = None

    def _log(self, ts: int, data: dict[str, float], _conf: Any) -> None:
        self.samples.append((time.monotonic(), ts, float(data["stateEstimate.z"])))

    def fly(self, connected: threading.Barrier, go: threading.Barrier, hover_s: float) -> None:
        try:
            with SyncCrazyflie(self.uri, cf=Crazyflie(rw_cache=self.cache)) as scf:
                cf = scf.cf
                # a parameter read on the wire (cflib's get_value answers from its cache)
                answered = threading.Event()
                cf.param.add_update_callback(group="ctrlMel", name="kp_xy",
                                             cb=lambda *_: answered.set())
                for _ in range(ROUND_TRIPS):
                    answered.clear()
                    t = time.monotonic()
                    cf.param.request_param_update("ctrlMel.kp_xy")
                    if not answered.wait(10):
                        raise TimeoutError("no answer to a parameter read in 10 s")
                    self.round_trips_s.append(time.monotonic() - t)
                lc = LogConfig("fleet", period_in_ms=10)
                lc.add_variable("stateEstimate.z", "float")
                lc.data_received_cb.add_callback(self._log)
                cf.log.add_config(lc)
                lc.start()
                connected.wait(timeout=120)
                time.sleep(1.0)  # samples on the floor first
                go.wait(timeout=30)
                cf.high_level_commander.takeoff(0.5, 2.0)
                time.sleep(2.0 + hover_s)
                cf.high_level_commander.land(0.0, 2.0)
                time.sleep(2.5)
                lc.stop()
        except Exception as exc:  # noqa: BLE001 - reported in the row
            self.error = f"{type(exc).__name__}: {exc}"
            connected.abort()
            go.abort()

    def figures(self, hover_s: float) -> dict[str, Any]:
        s = self.samples
        if self.error is not None or len(s) < 50:
            return {"uri": self.uri, "error": self.error or f"{len(s)} log samples"}
        floor = statistics.median(z for _, _, z in s[:20])
        rise = next(((h, ts) for h, ts, z in s if z > floor + RISE_M), None)
        offset = min(h - ts / 1000.0 for h, ts, _ in s)  # host s at onboard 0
        t_rise = None if rise is None else rise[1] / 1000.0 + offset
        hover = [z for _, ts, z in s if rise is not None and
                 rise[1] + hover_s * 1000 <= ts <= rise[1] + (hover_s + 2.0) * 1000]
        rt = sorted(self.round_trips_s)
        return {"uri": self.uri, "log_samples": len(s), "rise_host_s": t_rise,
                "hover_z_m": statistics.fmean(hover) if hover else None,
                "round_trip_ms_median": 1000 * statistics.median(rt), "round_trip_ms_max": 1000 * rt[-1]}


def one_fleet(n: int, clock: str, processes: int, hover_s: float, spacing: float, work: Path,
              cache: str) -> dict[str, Any]:
    fleet_file = work / f"crazyflies_{n}_{clock}_{processes}.yaml"
    cmd = [sys.executable, "-m", "cfrl.cli.main", "sim", "serve", "--drones", str(n), "--port", "0",
           "--clock", clock, "--processes", str(processes), "--spacing", str(spacing),
           "--deck", "lighthouse", "--eeprom", str(work / f"e{n}{clock}{processes}.json"),
           "--fleet-file", str(fleet_file), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    flyers: list[Flyer] = []
    cpu = None
    try:
        deadline = time.monotonic() + 120
        while not fleet_file.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                why = proc.communicate()[1][-500:]
                raise RuntimeError(f"sim serve --drones {n} did not come up: {why!r}")
            time.sleep(0.1)
        uris = [d.uri for d in load_fleet(fleet_file).drones]
        flyers = [Flyer(u, cache) for u in uris]
        connected, go = threading.Barrier(n), threading.Barrier(n)
        threads = [threading.Thread(target=f.fly, args=(connected, go, hover_s)) for f in flyers]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=300)
        cpu = _cpu_s(proc.pid)
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=60)
    summary = json.loads(out)
    # one drone: the one-drone summary (no rows, no world to share)
    served = summary.get("drones") or [dict(summary, name="cf1")]
    closest = summary.get("closest") or {"distance_m": None, "pair": None}
    rows = []
    for f, d in zip(flyers, served, strict=True):
        row = f.figures(hover_s)
        rt = d["realtime"]
        served_ms = summary["served_s"] * 1000.0
        row.update(name=d["name"], late_ms=rt["late_ms"], late_ms_max=rt["late_ms_max"],
                   skipped_ms=rt["skipped_ms"], firmware_errors=rt["errors"],
                   late_fraction=(rt["late_ms"] + rt["skipped_ms"]) / served_ms)
        rows.append(row)
    onboard = sum(d.get("onboard_ms", 0) for d in served)
    rises = [r["rise_host_s"] for r in rows if r.get("rise_host_s") is not None]
    skew = 1000 * (max(rises) - min(rises)) if len(rises) == n else None
    return {"drones": n, "clock": clock if n > 1 else "one drone", "processes": processes,
            "served_s": summary["served_s"],
            "rows": rows,
            "start_skew_ms": skew, "closest_m": closest["distance_m"],
            "closest_pair": closest["pair"],
            "server_cpu_per_s": cpu / summary["served_s"] if cpu is not None else None,
            # CPU per simulated drone-millisecond: the cost, whether or not the host kept up
            "server_cpu_ms_per_drone_ms": (1000 * cpu / onboard) if cpu is not None and onboard else None,
            "all_within_1pct_late": all(r["late_fraction"] <= LATE_LIMIT and "error" not in r for r in rows)}


def world_update_us(n: int, repeats: int = 20000) -> float:
    """µs of CPU per :meth:`Member.update` of one drone among ``n`` standing 0.5 m apart."""
    from cfrl.sim.world import World

    w = World("cost")
    members = [w.join(f"cf{i + 1}") for i in range(n)]
    for i, m in enumerate(members):
        m.place((0.5 * i, 0.0, 0.01))
    me, pos = members[0], [0.001, 0.0, 0.01]
    c = time.process_time()
    for k in range(repeats):
        me.update(k, pos)
    return (time.process_time() - c) * 1e6 / repeats


def _print(r: dict[str, Any]) -> None:
    worst = max(r["rows"], key=lambda x: x["late_fraction"])
    rts = [x["round_trip_ms_median"] for x in r["rows"] if "round_trip_ms_median" in x]
    skew = "n/a" if r["start_skew_ms"] is None else f"{r['start_skew_ms']:.1f} ms"
    print(f"N={r['drones']} ({r['clock']}, {r['processes']} process(es)): worst drone {worst['name']} "
          f"{worst['late_ms']} ms late, "
          f"{worst['skipped_ms']} ms skipped of {r['served_s']:.1f} s "
          f"({100 * worst['late_fraction']:.1f} %); start skew {skew}; "
          f"round trip median {max(rts) if rts else float('nan'):.1f} ms (worst drone); "
          f"closest {r['closest_m']} m; server CPU {r['server_cpu_per_s'] or float('nan'):.2f} s/s, "
          f"{r['server_cpu_ms_per_drone_ms'] or float('nan'):.2f} ms per drone-ms",
          flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--clock", nargs="+", default=["threads", "shared"],
                    help="fleet clocks to measure side by side (sim serve --clock)")
    ap.add_argument("--processes", type=int, nargs="+", default=[1, 2],
                    help="worker processes to measure (sim serve --processes; the threads clock)")
    ap.add_argument("--hover", type=float, default=5.0, help="hover time, s")
    ap.add_argument("--spacing", type=float, default=0.5, help="m between the drones' starts")
    args = ap.parse_args()
    load_before = os.getloadavg()
    cflib.crtp.init_drivers()
    fleets = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cache = str(work / "toc_cache")
        os.makedirs(cache)
        for n in args.drones:
            # one drone: the one-drone server; a fleet: each clock in one process, then the
            # threads clock split over each number of worker processes
            configs = [(args.clock[0], 1)] if n == 1 else \
                [(c, 1) for c in args.clock] + [("threads", k) for k in args.processes if 1 < k <= n]
            for clock, k in configs:
                r = one_fleet(n, clock, k, args.hover, args.spacing, work, cache)
                fleets.append(r)
                _print(r)
    largest = {}
    for clock, k in [(c, 1) for c in args.clock] + [("threads", k) for k in args.processes if k > 1]:
        name = clock if k == 1 else f"{clock}_{k}_processes"
        ok = [r["drones"] for r in fleets if r["all_within_1pct_late"]
              and (r["drones"] == 1 or (r["clock"] == clock and r["processes"] == k))]
        largest[name] = max(ok) if ok else 0
        print(f"largest N with every drone within 1 % late, {name}: {largest[name]} "
              f"(on {os.cpu_count()} cores, load {load_before[0]:.1f} before)")
    world_cost = {str(n): world_update_us(n) for n in args.drones}
    print("world update per physics step, us: "
          + ", ".join(f"N={n} {v:.1f}" for n, v in world_cost.items()))
    path = write_result("fleet_scale", {"hover_s": args.hover, "spacing_m": args.spacing,
                                        "world_update_us": world_cost,
                                        "late_limit": LATE_LIMIT, "fleets": fleets,
                                        "largest_realtime_n": largest}, load_before)
    print(path)


if __name__ == "__main__":
    main()
