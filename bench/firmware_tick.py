"""The simulated Crazyflie's cost per firmware tick: how much of each real-time millisecond it uses.

``sim://`` runs the firmware at 1 kHz of wall time in one Python thread, beside cflib's threads
and the flight loop, under one interpreter lock.  A tick that costs more than about half a
millisecond of CPU leaves the drone behind the wall clock on a busy 2-core machine (the
real-time flights then slow down, and their verdicts with them), so this is the figure to
watch.  For each airframe (the CF2X with the Flow deck, the calibrated CF2.1
``nanobench-cf21-fwcal`` with the Lighthouse deck) and each controller (PID, Mellinger) it
times, in CPU seconds of this process (best of ``--repeats``), 2 s on the floor and 2 s in a
hover at 0.5 m after a high-level take-off sent as the CRTP packet cflib sends.

Side by side in the same run: the calibrated model's actuator chain (battery filter, the
firmware's cubic compensation, the thrust curve) for one drone on the batched numpy path, as
the firmware ran it before, and on the plain-float path it runs now (bit-identical results,
tests/sim/test_effects.py).

Writes ``bench/results/firmware_tick.json``.

Run: PYTHONPATH=. .venv/bin/python bench/firmware_tick.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_io import write_result  # noqa: E402

from cfrl.firmware.firmware import Firmware  # noqa: E402
from cfrl.firmware.options import parse_uri  # noqa: E402
from cfrl.sim.effects import Actuator  # noqa: E402
from cfrl.sim.models import load_named  # noqa: E402

CASES = {"cf2x_flow": "sim://?deck=flow", "cf21_fwcal_lighthouse": "sim://?deck=lighthouse&model=nanobench-cf21-fwcal"}
CONTROLLERS = {"pid": 1, "mellinger": 2}
TICKS = 2000
PORT_PARAM, CH_PARAM_WRITE = 2, 2
PORT_HL, HL_TAKEOFF_2 = 8, 7


def _header(port: int, channel: int) -> bytes:
    return bytes([((port & 0x0F) << 4) | (channel & 0x03)])


def _cpu_ms_per_tick(fw: Firmware, ticks: int) -> float:
    c0 = time.process_time()
    fw.advance(ticks)
    return (time.process_time() - c0) * 1000.0 / ticks


def one_case(uri: str, controller: int) -> dict[str, float]:
    """CPU ms per tick on the floor and in a 0.5 m hover, one fresh firmware."""
    fw = Firmware(parse_uri(uri), lambda *_: None)
    try:
        pid = fw.params.toc.ids["stabilizer.controller"]
        fw.post(_header(PORT_PARAM, CH_PARAM_WRITE) + struct.pack("<HB", pid, controller), None)
        fw.advance(500)  # the estimator settles
        ground = _cpu_ms_per_tick(fw, TICKS)
        fw.post(_header(PORT_HL, 0) + struct.pack("<BBff?f", HL_TAKEOFF_2, 0, 0.5, 0.0, True, 2.0), None)
        fw.advance(3000)  # the take-off and its settling
        hover = _cpu_ms_per_tick(fw, TICKS)
        z = float(fw.truth_pos[2])
    finally:
        fw.close()
    if abs(z - 0.5) > 0.1:
        raise RuntimeError(f"{uri}: the drone is at {z:.2f} m, not hovering at 0.5 m")
    return {"ground_cpu_ms_per_tick": ground, "hover_cpu_ms_per_tick": hover, "hover_z_m": z}


def actuator_paths(repeats: int, n: int = 5000) -> dict[str, float]:
    """µs per step of the calibrated model's actuator for one drone, on both paths."""
    named = load_named("nanobench-cf21-fwcal")
    u = np.array([[30000.0, 31000.0, 32000.0, 33000.0]])
    v = np.array([3.9])
    out = {}
    for name in ("batched_numpy", "plain_float"):
        act = Actuator([named.effects], 0.001, [named.model])
        fn = (lambda a=act: a._step_batch(u, v)) if name == "batched_numpy" else \
            (lambda a=act: a.step_one([30000.0, 31000.0, 32000.0, 33000.0], 3.9))
        best = float("inf")
        for _ in range(repeats):
            c0 = time.process_time()
            for _ in range(n):
                fn()
            best = min(best, (time.process_time() - c0) / n * 1e6)
        out[f"{name}_us_per_step"] = best
    out["ratio"] = out["batched_numpy_us_per_step"] / out["plain_float_us_per_step"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    load_before = os.getloadavg()
    cases: dict[str, dict[str, dict[str, float]]] = {}
    for case, uri in CASES.items():
        cases[case] = {}
        for ctrl, value in CONTROLLERS.items():
            runs = [one_case(uri, value) for _ in range(args.repeats)]
            cases[case][ctrl] = {k: min(r[k] for r in runs) for k in ("ground_cpu_ms_per_tick",
                                                                       "hover_cpu_ms_per_tick")}
            cases[case][ctrl]["hover_z_m"] = runs[-1]["hover_z_m"]
            c = cases[case][ctrl]
            print(f"{case:24s} {ctrl:10s} floor {c['ground_cpu_ms_per_tick']:.3f} ms/tick, "
                  f"hover {c['hover_cpu_ms_per_tick']:.3f} ms/tick of CPU (1 ms of drone time each)")
    act = actuator_paths(args.repeats)
    print(f"calibrated CF2.1 actuator, one drone: {act['batched_numpy_us_per_step']:.1f} µs batched numpy, "
          f"{act['plain_float_us_per_step']:.1f} µs plain floats ({act['ratio']:.1f}x)")
    path = write_result("firmware_tick", {"ticks": TICKS, "repeats": args.repeats, "cases": cases,
                                          "actuator_one_drone": act}, load_before=load_before)
    print(f"-> {path}")


if __name__ == "__main__":
    main()
