"""Two flight-layer behaviours on ``sim://``, measured side by side in one run.

1. **A step judged on the drone's clock while the drone is starved.**  ``cfrl fly step``
   (z, 0.5 m, Lighthouse) flown on a quiet drone, then ``--repeats`` times with the simulated
   firmware's ticks slowed for ``--starve-s`` s of wall time 0.3 s after the step (each tick at
   least 2 ms: the drone's clock falls behind the wall clock and catches up, as on a loaded
   machine).  For each flight: the rise time the command reports (timed on the onboard clock
   from the tick the drone took the step) and, from the same samples, the rise timed on
   trajectory time (the host's intent mapped through the setpoints the drone took, the way
   ``fly step`` timed it before: the baseline), with the drone's lateness; and a 4 s helix
   quiet and starved (RMSE: a starved drone takes the setpoints that came while its thread
   was behind when it gets to them, so it holds stale ones and then jumps), then the same
   helix quiet and starved flown ``--uploaded`` (the drone's planner flies it from its
   trajectory memory on its own clock: nothing to go stale).
2. **The drone held between streamed phases.**  A short step flown through the flight job,
   whose body then keeps the host busy ``--pause-s`` s before the landing (as a flight judging
   its result does): the simulator's true altitude over the pause, with the session's
   setpoint keeper (``cfrl/flight/keeper.py``) and with it switched off in this process (the
   baseline: the firmware's watchdog stops the motors 2 s after the last setpoint).

Results go to ``bench/results/flight_clock.json``.

    .venv/bin/python bench/flight_clock.py [--repeats 3] [--starve-s 0.7] [--pause-s 3]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_result  # noqa: E402

STEP_AFTER_S = 1.3  # into the trajectory: 0.3 s after the step (at --settle 1.0)
TICK_S = 0.002


def _env(root: Path) -> None:
    os.environ["CFRL_SIM_EEPROM"] = str(root / "eeprom.json")
    os.environ.pop("CFRL_URI", None)
    (root / "no-config.toml").write_text("")
    os.environ["CFRL_CONFIG"] = str(root / "no-config.toml")


def flights(repeats: int, starve_s: float) -> list[dict]:
    from cfrl.analysis.metrics import step_response
    from cfrl.firmware.firmware import Firmware
    from cfrl.flight.session import FlightSession
    from cfrl.services import fly as fly_service

    state: dict = {"start": None, "flight": None}
    event, advance, metrics = FlightSession.event, Firmware.advance, fly_service.step_metrics

    def starting(self, phase, detail=""):  # noqa: ANN001 - the session's own signature
        if phase == "trajectory_start" and state["starve"]:
            state["start"] = time.monotonic() + STEP_AFTER_S
        event(self, phase, detail)

    def slow(self, n):  # noqa: ANN001
        s = state["start"]
        if n and s is not None and s <= time.monotonic() < s + starve_s:
            time.sleep(n * TICK_S)
        advance(self, n)

    def keep_flight(flight, step):  # noqa: ANN001
        state["flight"], state["step"] = flight, step
        return metrics(flight, step)

    FlightSession.event, Firmware.advance = starting, slow
    fly_service.step_metrics = keep_flight
    rows = []
    plan = [("quiet", "step")] + [("starved", "step")] * repeats + [
        (how, kind) for kind in ("helix", "uploaded helix") for how in ("quiet", "starved")]
    try:
        for how, kind in plan:
            state.update(start=None, starve=how == "starved")
            row = {"kind": kind, "starved": how == "starved"}
            if kind.endswith("helix"):
                s = fly_service.fly_helix(deck="lighthouse", duration=4.0,
                                          uploaded=kind == "uploaded helix").summary
                row.update(rmse_m=s["rmse_m"], truth_rmse_m=s["truth_rmse_m"], clock=s["clock"],
                           rmse_max_m=max(s["rmse_m"].values()), sim_realtime=s["sim_realtime"])
            else:
                res = fly_service.fly_step(axis="z", size=0.5, deck="lighthouse", settle_s=1.0, duration=3.0)
                s = res.summary
                f, step = state["flight"], state["step"]
                j = f.truth
                k = j.t >= step.t_step
                on_traj = step_response(j.t[k] - step.t_step, j.pos[k, 2], 0.5, 1.0)
                row.update(rise_s=s["truth"]["rise_time_s"], rise_on_trajectory_time_s=on_traj.rise_time_s,
                           estimate_rise_s=s["rise_time_s"], clock=s["clock"], sim_realtime=s["sim_realtime"])
            rows.append(row)
            print(json.dumps(rows[-1]), flush=True)
    finally:
        FlightSession.event, Firmware.advance = event, advance
        fly_service.step_metrics = metrics
    return rows


def paused_flight(root: Path, pause_s: float, keeper: bool) -> dict:
    from cfrl.control.trajectories import Step
    from cfrl.flight.session import FlightSession
    from cfrl.flight.trajectory import fly
    from cfrl.services.flight_run import run_flight

    step = Step(start=(0.0, 0.0, 0.5), axis=2, size=0.3, t_step=0.5, duration=2.0)
    seen: dict = {}

    def body(ctx) -> dict:  # noqa: ANN001
        fly(ctx.session, step, step.duration, "step")
        t0 = time.time()
        time.sleep(pause_s)
        seen["pause"] = (t0, time.time())
        seen["kept"] = ctx.session.kept_so_far()
        host, _, vals = ctx.streams.snapshot("truth")
        seen["truth"] = (np.asarray(host), np.asarray(vals))
        return {}

    keep = FlightSession.keep
    if not keeper:
        FlightSession.keep = lambda self: None
    try:
        s = run_flight(command="bench hold", command_line="bench hold", uri=None, deck="lighthouse",
                       gains=None, log=None, limits=None, progress=None, setpoints="position",
                       rate_hz=50.0, body=body, trajectory="step")
    finally:
        FlightSession.keep = keep
    t0, t1 = seen["pause"]
    host, vals = seen["truth"]
    z = vals[(host > t0) & (host < t1), 2]
    fell = np.flatnonzero(z < 0.7)
    first = host[(host > t0) & (host < t1)][fell[0]] - t0 if len(fell) else None
    row = {"keeper": keeper, "pause_s": pause_s, "hold_z_m": 0.8, "truth_z_min_m": float(z.min()),
           "truth_z_max_m": float(z.max()), "below_0_7_m_after_s": first, "resent": seen["kept"],
           "sim_realtime": s["sim_realtime"]}
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--starve-s", type=float, default=0.7)
    ap.add_argument("--pause-s", type=float, default=3.0)
    a = ap.parse_args()
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        _env(Path(tmp))
        flown = flights(a.repeats, a.starve_s)
        held = [paused_flight(Path(tmp), a.pause_s, keeper) for keeper in (True, False)]
    steps = [r for r in flown if r["kind"] == "step"]
    helices = [r for r in flown if r["kind"] == "helix"]
    uploaded = [r for r in flown if r["kind"] == "uploaded helix"]

    def pick(key: str) -> list:
        return [r[key] for r in steps if r["starved"]]

    out = {
        "step": {"settle_s": 1.0, "size_m": 0.5, "starve_after_s": STEP_AFTER_S, "starve_s": a.starve_s,
                 "tick_s": TICK_S, "flights": steps,
                 "quiet_rise_s": steps[0]["rise_s"],
                 "starved_rise_s": pick("rise_s"),
                 "starved_rise_on_trajectory_time_s": pick("rise_on_trajectory_time_s"),
                 "starved_late_ms_max": [r["sim_realtime"]["late_ms_max"] for r in steps if r["starved"]]},
        "helix": {"duration_s": 4.0, "flights": helices,
                  "quiet_rmse_max_m": helices[0]["rmse_max_m"],
                  "starved_rmse_max_m": helices[1]["rmse_max_m"]},
        "uploaded_helix": {"duration_s": 4.0, "flights": uploaded,
                           "quiet_rmse_max_m": uploaded[0]["rmse_max_m"],
                           "starved_rmse_max_m": uploaded[1]["rmse_max_m"],
                           "starved_late_ms_max": uploaded[1]["sim_realtime"]["late_ms_max"]},
        "hold": {"with_keeper": held[0], "without_keeper": held[1]},
    }
    print(write_result("flight_clock", out, load))


if __name__ == "__main__":
    main()
