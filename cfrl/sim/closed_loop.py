"""Closed-loop flights in simulation: a controller at 500 Hz on a physics backend.

This is the fast path (no CRTP) that the RL envs and ``cfrl sim`` commands use; the
simulated firmware behind CRTP runs the same controller code on the same physics.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.mellinger import DT
from cfrl.control.ops import BATCH
from cfrl.control.setpoint import Setpoint
from cfrl.control.stabilizer import Stabilizer
from cfrl.control.trajectories import Trajectory
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.sim.aero import AeroOptions
from cfrl.sim.backend import Physics, make_physics
from cfrl.sim.state import DroneState

RAD2DEG = 180.0 / math.pi


@dataclass
class FlightTrace:
    """A simulated flight sampled at the control rate.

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


def hover_state(pos: np.ndarray, model: CF2X = DEFAULT_MODEL, n: int = 1) -> DroneState:
    """Drones in the air at ``pos`` (m), level, rotors at hover speed."""
    s = DroneState.at_rest(n, np.asarray(pos, dtype=float))
    s.rpm[:] = model.hover_rpm
    return s


class BatchGains:
    """Gains as per-drone arrays of shape (N,) for the batched controller."""

    def __init__(self, gains: list[MellingerGains] | MellingerGains, n: int) -> None:
        sets = gains if isinstance(gains, list) else [gains] * n
        if len(sets) != n:
            raise ValueError("one gain set per drone")
        for name, _ in sets[0].to_dict().items():
            setattr(self, name, np.array([getattr(g, name) for g in sets], dtype=float))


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
) -> FlightTrace:
    """Fly one drone along ``trajectory`` from hover at its start; return the trace.

    ``realtime`` paces the loop to the wall clock (for watching it in the pybullet GUI).

    ``controller`` selects the firmware controller, ``mellinger`` (with ``gains``) or ``pid``
    (the firmware's cascaded PID at its defaults; ``gains`` then has no effect).
    """
    duration = trajectory.duration if duration is None else duration
    phys = backend if not isinstance(backend, str) else make_physics(
        backend, n=1, dt=DT, model=model, aero=aero)
    p0 = np.asarray(trajectory.sample(0.0)[0] if start is None else start, dtype=float)
    phys.reset(hover_state(p0, phys.model))
    steps = int(round(duration / DT))
    times = np.arange(steps) * DT
    ref_p, ref_v, ref_a = trajectory.sample(times)
    stab = Stabilizer(controller, gains)
    pos = np.empty((steps, 3))
    vel = np.empty((steps, 3))
    quat = np.empty((steps, 4))
    pwm_log = np.empty((steps, 4))
    rp, rv, ra = ref_p.tolist(), ref_v.tolist(), ref_a.tolist()
    t_wall0 = time.perf_counter()
    try:
        for k in range(steps):
            if realtime:
                lag = k * DT - (time.perf_counter() - t_wall0)
                if lag > 0:
                    time.sleep(lag)
            s = phys.state()
            p, v, q, w = s.pos[0], s.vel[0], s.quat[0], s.omega[0]
            pos[k], vel[k], quat[k] = p, v, q
            sp = Setpoint(pos=rp[k], vel=rv[k], acc=ra[k])
            gyro = (w * RAD2DEG).tolist()
            pwm = stab.step_500hz(sp, p.tolist(), v.tolist(), q.tolist(), gyro)
            pwm_log[k] = pwm
            phys.step(np.array([pwm]))
    finally:
        if isinstance(backend, str):
            phys.close()
    return FlightTrace(t=times, pos=pos, vel=vel, ref=ref_p, quat=quat, pwm=pwm_log,
                       meta={"backend": backend if isinstance(backend, str) else "custom",
                             "trajectory": trajectory.name, "model": model.name,
                             "controller": controller})


def fly_batch(
    trajectory: Trajectory,
    gains: list[MellingerGains] | MellingerGains,
    n: int,
    duration: float | None = None,
    model: CF2X = DEFAULT_MODEL,
    aero: AeroOptions | None = None,
    record: bool = True,
) -> FlightTrace:
    """Fly ``n`` drones (numpy backend) along one trajectory, each with its own gains.

    Arrays in the trace are (T, N, …).  ``record=False`` keeps only the final state (for
    benchmarks).
    """
    duration = trajectory.duration if duration is None else duration
    phys = make_physics("numpy", n=n, dt=DT, model=model, aero=aero)
    p0 = np.asarray(trajectory.sample(0.0)[0], dtype=float)
    phys.reset(hover_state(p0, model, n))
    g = BatchGains(gains, n)
    stab = Stabilizer("mellinger", g, ops=BATCH)
    steps = int(round(duration / DT))
    times = np.arange(steps) * DT
    ref_p, ref_v, ref_a = trajectory.sample(times)
    keep = steps if record else 1
    pos = np.empty((keep, n, 3))
    vel = np.empty((keep, n, 3))
    quat = np.empty((keep, n, 4))
    pwm_log = np.empty((keep, n, 4))
    for k in range(steps):
        s = phys.state()
        sp = Setpoint(pos=ref_p[k], vel=ref_v[k], acc=ref_a[k])
        pwm = np.stack(stab.step_500hz(sp, s.pos, s.vel, s.quat, s.omega * RAD2DEG), axis=-1)
        j = k if record else 0
        pos[j], vel[j], quat[j], pwm_log[j] = s.pos, s.vel, s.quat, pwm
        phys.step(pwm)
    return FlightTrace(t=times if record else times[-1:], pos=pos, vel=vel,
                       ref=ref_p if record else ref_p[-1:], quat=quat, pwm=pwm_log,
                       meta={"backend": "numpy", "trajectory": trajectory.name, "n": n})


__all__ = ["FlightTrace", "fly", "fly_batch", "hover_state", "GRAVITY"]
