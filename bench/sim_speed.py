"""Closed-loop simulation speed: the firmware's stabilizer on the physics, on the kernel.

Measures single-drone physics steps/s on each backend (``fly``: Mellinger + physics on 2 ms
steps, two 1 kHz ticks each), batched numpy drone-steps/s at N (default 1024) with the
Mellinger in the loop (``fly_batch``), with the PID in the loop, and bare batched physics (the
same PWM every step, no controller), and writes ``bench/results/sim_speed.json`` (targets:
pybullet >= 10 000 steps/s, batched with the Mellinger >= 2 500 000 drone-steps/s).  The
kernel's loops run compiled (numba, :mod:`cfrl.sim.fused`); the batched figures are also
taken on the numpy fallback (``numpy_fallback``), the kernel as it was before.  Each figure is the best of
``--repeats`` runs: on a shared machine the best run is the one least slowed by other work.
Each rate is given per wall-clock second and per CPU second of this process (``cpu``): on a
loaded machine the wall-clock rate measures the load, the CPU rate still the code.

Run: PYTHONPATH=. .venv/bin/python bench/sim_speed.py [--n 1024] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_io import write_result  # noqa: E402

from cfrl.control.gains import FIRMWARE_DEFAULTS  # noqa: E402
from cfrl.control.trajectories import Helix  # noqa: E402
from cfrl.sim import fused  # noqa: E402
from cfrl.sim.closed_loop import DT, fly, fly_batch  # noqa: E402
from cfrl.sim.numpy_backend import NumpyPhysics  # noqa: E402
from cfrl.sim.state import hover_state  # noqa: E402

TARGET_BATCH = 2_500_000
TARGET_PYBULLET = 10_000


def best_of(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """The shortest wall time and the shortest CPU time of ``repeats`` runs, s."""
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def batch_rates(n: int, repeats: int, pid: bool = True) -> dict[str, float]:
    """Drone-steps per wall and per CPU second at N drones: the Mellinger and (``pid``) the PID
    in the loop, and bare physics (1 s of flight each)."""
    short = Helix(duration=1.0)
    steps = int(round(1.0 / DT))
    work = n * steps
    out: dict[str, float] = {}
    runs = {"closed_loop": lambda: fly_batch(short, FIRMWARE_DEFAULTS, n, record=False),
            "closed_loop_pid": lambda: fly_batch(short, FIRMWARE_DEFAULTS, n, record=False,
                                                 controller="pid"),
            "bare_physics": lambda: bare_physics(n, steps)}
    if not pid:
        del runs["closed_loop_pid"]
    for name, fn in runs.items():
        wall, cpu = best_of(fn, repeats)
        out[f"{name}_drone_steps_per_s"] = work / wall
        out[f"{name}_drone_steps_per_cpu_s"] = work / cpu
    return out


def bare_physics(n: int, steps: int) -> None:
    phys = NumpyPhysics(n=n, dt=DT)
    phys.reset(hover_state(np.array([0.0, 0.0, 1.0]), n=n))
    pwm = np.full((n, 4), 40000.0)
    for _ in range(steps):
        phys.step(pwm)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    load_before = os.getloadavg()
    helix = Helix(duration=4.0)
    steps = int(round(4.0 / DT))
    single, single_cpu = {}, {}
    for backend in ("pybullet", "numpy"):
        wall, cpu = best_of(lambda b=backend: fly(helix, FIRMWARE_DEFAULTS, backend=b), args.repeats)
        single[backend], single_cpu[backend] = steps / wall, steps / cpu
    compiled = fused.AVAILABLE
    fly_batch(Helix(duration=0.01), FIRMWARE_DEFAULTS, 2, controller="pid")  # compile (or load)
    batch = batch_rates(args.n, args.repeats)
    fused.AVAILABLE = False  # the numpy/Python kernel, as before the compiled loops
    # (without the PID: the fallback runs one Python PID per drone, some minutes at N = 1024)
    fallback = batch_rates(args.n, args.repeats, pid=False)
    fused.AVAILABLE = compiled
    batched, batched_cpu = batch["closed_loop_drone_steps_per_s"], batch["closed_loop_drone_steps_per_cpu_s"]
    bare, bare_cpu = batch["bare_physics_drone_steps_per_s"], batch["bare_physics_drone_steps_per_cpu_s"]
    data = {"physics_step_s": DT, "n": args.n, "repeats": args.repeats, "compiled": compiled,
            "single": {"pybullet_steps_per_s": single["pybullet"], "numpy_steps_per_s": single["numpy"],
                       "pybullet_steps_per_cpu_s": single_cpu["pybullet"],
                       "numpy_steps_per_cpu_s": single_cpu["numpy"]},
            "batch": {**batch, "target_drone_steps_per_s": TARGET_BATCH},
            "numpy_fallback": fallback,
            "load_avg_1min_after": os.getloadavg()[0]}
    path = write_result("sim_speed", data, load_before=load_before)
    print(f"single drone, pybullet : {single['pybullet']:>12,.0f} steps/s (target {TARGET_PYBULLET:,})")
    print(f"single drone, numpy    : {single['numpy']:>12,.0f} steps/s")
    print(f"batched, N={args.n}, Mellinger + physics: {batched:>12,.0f} drone-steps/s "
          f"({batched_cpu:,.0f} per CPU second; target {TARGET_BATCH:,})")
    print(f"batched, N={args.n}, bare physics       : {bare:>12,.0f} drone-steps/s "
          f"({bare_cpu:,.0f} per CPU second)")
    print(f"batched, N={args.n}, PID + physics      : {batch['closed_loop_pid_drone_steps_per_s']:>12,.0f}"
          f" drone-steps/s ({batch['closed_loop_pid_drone_steps_per_cpu_s']:,.0f} per CPU second)")
    fb = fallback["closed_loop_drone_steps_per_cpu_s"]
    print(f"numpy fallback, N={args.n}, Mellinger + physics: {fb:,.0f} drone-steps per CPU second")
    print(f"(1-min load average {load_before[0]:.2f} before, {data['load_avg_1min_after']:.2f} after, "
          f"on {os.cpu_count()} cores) -> {path}")


if __name__ == "__main__":
    main()
