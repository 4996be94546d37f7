"""Closed-loop flights in simulation along a trajectory, on the kernel (no CRTP).

The fast path that ``cfrl sim`` commands and the benchmarks use: :class:`~cfrl.sim.kernel.ClosedLoop`
runs the firmware's stabilizer ticks on the physics, one drone or a batch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.setpoint import Setpoint
from cfrl.control.trajectories import Trajectory
from cfrl.errors import ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.sim.aero import AeroOptions
from cfrl.sim.backend import Physics, make_physics
from cfrl.sim.kernel import TICK_S, ClosedLoop
from cfrl.sim.models import NamedModel
from cfrl.sim.state import hover_state

DT = 2 * TICK_S
"""Physics step of these flights, s: the firmware on a 2 ms step (two 1 kHz ticks per step)."""


@dataclass
class FlightTrace:
    """A simulated flight sampled at the physics rate.

    t (T,) s; pos, vel (T, 3) m and m/s; ref (T, 3) reference position m; quat (T, 4);
    pwm (T, 4) motor commands.  For a batch every array gains a drone axis after time.
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    ref: np.ndarray
    quat: np.ndarray
    pwm: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)


def fly(
    trajectory: Trajectory,
    gains: MellingerGains = FIRMWARE_DEFAULTS,
    backend: str | Physics = "numpy",
    duration: float | None = None,
    model: CF2X = DEFAULT_MODEL,
    aero: AeroOptions | None = None,
    start: np.ndarray | None = None,
    controller: str = "mellinger",
    realtime: bool = False,
    gui: bool = False,
) -> FlightTrace:
    """Fly one drone along ``trajectory`` from hover at its start; return the trace.

    ``realtime`` paces the loop to the wall clock; ``gui`` opens the pybullet GUI (backend
    ``pybullet`` only) and flies in real time, to watch it.

    ``controller`` selects the firmware controller, ``mellinger`` (with ``gains``) or ``pid``
    (the firmware's cascaded PID at its defaults; ``gains`` then has no effect).
    """
    duration = trajectory.duration if duration is None else duration
    if gui and backend != "pybullet":
        raise ConfigError("--gui needs --backend pybullet")
    realtime = realtime or gui
    phys = backend if not isinstance(backend, str) else make_physics(
        backend, n=1, dt=DT, model=model, aero=aero, gui=gui)
    loop = ClosedLoop(1, controller, gains, phys.model, ticks_per_step=2, physics=phys)
    p0 = np.asarray(trajectory.sample(0.0)[0] if start is None else start, dtype=float)
    loop.set_state(hover_state(p0, phys.model))
    steps = int(round(duration / DT))
    times = np.arange(steps) * DT
    ref_p, ref_v, ref_a = trajectory.sample(times)
    rp, rv, ra = ref_p.tolist(), ref_v.tolist(), ref_a.tolist()
    t_wall0 = time.perf_counter()

    def setpoint(k: int) -> Setpoint:
        if realtime:
            lag = k * DT - (time.perf_counter() - t_wall0)
            if lag > 0:
                time.sleep(lag)
        return Setpoint(pos=rp[k], vel=rv[k], acc=ra[k])

    try:
        rec = loop.run(steps, setpoint)
    finally:
        if isinstance(backend, str):
            loop.close()
    return FlightTrace(t=times, pos=rec.pos[:, 0], vel=rec.vel[:, 0], ref=ref_p, quat=rec.quat[:, 0],
                       pwm=rec.pwm[:, 0],
                       meta={"backend": backend if isinstance(backend, str) else "custom",
                             "trajectory": trajectory.name, "model": model.name,
                             "controller": controller})


def fly_batch(
    trajectory: Trajectory,
    gains: list[MellingerGains] | MellingerGains,
    n: int,
    duration: float | None = None,
    model: CF2X | list[CF2X] = DEFAULT_MODEL,
    aero: AeroOptions | None = None,
    record: bool = True,
    controller: str = "mellinger",
) -> FlightTrace:
    """Fly ``n`` drones (numpy backend) along one trajectory, each with its own gains (and
    model, when ``model`` is a list of one per drone).

    Arrays in the trace are (T, N, …).  ``record=False`` keeps only the state before the
    last step (for benchmarks).
    """
    duration = trajectory.duration if duration is None else duration
    loop = ClosedLoop(n, controller, gains, model, aero, ticks_per_step=2)
    p0 = np.asarray(trajectory.sample(0.0)[0], dtype=float)
    start = hover_state(p0, DEFAULT_MODEL, n)
    # each drone's rotors at its own hover speed
    start.rpm[:] = np.reshape(np.asarray(loop.physics.params.hover_rpm), (-1, 1))
    loop.set_state(start)
    steps = int(round(duration / DT))
    times = np.arange(steps) * DT
    ref_p, ref_v, ref_a = trajectory.sample(times)
    rec = loop.run(steps, lambda k: Setpoint(pos=ref_p[k], vel=ref_v[k], acc=ref_a[k]), record)
    return FlightTrace(t=times if record else times[-1:], pos=rec.pos, vel=rec.vel,
                       ref=ref_p if record else ref_p[-1:], quat=rec.quat, pwm=rec.pwm,
                       meta={"backend": "numpy", "trajectory": trajectory.name, "n": n})


__all__ = ["DT", "FlightTrace", "fly", "fly_batch", "hover_state"]


def fly_named(trajectory: Trajectory, gains: MellingerGains, named: NamedModel,
              duration: float | None = None, settle_s: float = 0.0) -> FlightTrace:
    """Fly one drone of the calibrated model ``named`` along ``trajectory`` with its identified
    effects between the controller and the rotors (:func:`cfrl.sim.population.run`, numpy
    physics on the firmware's 1 ms tick, as the population evaluations fly it), from hover at
    the trajectory's start.  ``settle_s`` s of hover there come first (not in the trace): a
    real flight takes off and hovers before its manoeuvre."""
    from cfrl.sim.population import run

    duration = trajectory.duration if duration is None else duration
    loop = ClosedLoop(1, "mellinger", gains, named.model, named.aero, ticks_per_step=1)
    p0 = np.asarray(trajectory.sample(0.0)[0], dtype=float)
    loop.set_state(hover_state(p0, named.model))
    settle = int(round(settle_s / loop.dt))
    steps = settle + int(round(duration / loop.dt))
    times = np.arange(steps) * loop.dt - settle_s
    ref_p, ref_v, ref_a = trajectory.sample(np.clip(times, 0.0, None))
    ref_v[:settle] = 0.0
    ref_a[:settle] = 0.0
    try:
        rec = run(loop, steps, lambda k: Setpoint(pos=ref_p[k], vel=ref_v[k], acc=ref_a[k]),
                  [named.effects], [named.model])
    finally:
        loop.close()
    k = slice(settle, None)
    return FlightTrace(t=times[k], pos=rec.pos[k, 0], vel=rec.vel[k, 0], ref=ref_p[k], quat=rec.quat[k, 0],
                       pwm=rec.pwm[k, 0],
                       meta={"backend": "numpy", "trajectory": trajectory.name, "model": named.name,
                             "effects": True, "controller": "mellinger"})
