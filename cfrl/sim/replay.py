"""Fly a recorded setpoint stream in simulation, on the fast path (no CRTP).

The stream is what a real drone's controller received (``ctrltarget``): position and yaw,
each sample held until the next, motors stopped where it is inactive.  It is flown as
Commander position setpoints are: position and yaw only, no velocity or acceleration
feed-forward, with the same firmware controller (PID or Mellinger) on the closed-loop kernel
(:mod:`cfrl.sim.kernel`).  Several candidate models fly the same stream side by side, one
drone of the batch each (calibration).

The kernel runs the firmware's loop as the link replay's simulated Crazyflie does (1 kHz
ticks on a 1 ms physics step, a fresh gyro sample every tick): before, this path stepped the
physics at 2 ms with two ticks per sample, and with a weaker thrust map than the default's
(a calibrated model, scale <= 0.9) the Mellinger could not take off that way.

Frames: the simulated floor is z = 0 and a drone standing on it has its centre at the model's
``collision_half_height``, whereas a motion-capture frame puts the resting drone wherever its
markers are.  The flight is therefore flown in a frame translated by ``origin`` (the real
drone's resting position, less the half height in z) and translated back, so that simulated
and real positions compare directly.  A translation changes nothing else: the floor is flat
and the controllers depend on position errors only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.errors import ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.realdata.estimate_error import logged_estimate_error
from cfrl.realdata.flight import RealFlight, SetpointStream
from cfrl.sim.aero import AeroOptions
from cfrl.sim.effects import NONE, Effects
from cfrl.sim.effects_loop import EffectsStep
from cfrl.sim.kernel import TICK_S, ClosedLoop, Recording
from cfrl.sim.state import DroneState

TICKS_PER_STEP = 1
"""Firmware ticks per physics step in a replay: 1, the link replay's 1 ms step."""
TAIL_S = 1.0
"""Simulated time after the last active setpoint (the drone drops and comes to rest), s."""


@dataclass
class ReplayTrace:
    """Simulated flights of a setpoint stream, sampled at the stream's times.

    ``t`` (T,) s as in the stream; ``pos``/``vel`` (T, N, 3) m, m/s and ``quat`` (T, N, 4) in
    the real flight's frame, one column per model; ``pwm`` (T, N, 4) motor commands; ``ref``
    (T, 3) the setpoint position m and ``active`` (T,) where it was given.  Samples before the
    first active setpoint are the drone at rest (motors off, nothing moves); samples later
    than ``TAIL_S`` after the last one hold the last simulated state.
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    pwm: np.ndarray
    ref: np.ndarray
    active: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def single(self, j: int = 0) -> ReplayTrace:
        """The trace of model ``j`` alone, arrays without the model axis."""
        return ReplayTrace(self.t, self.pos[:, j], self.vel[:, j], self.quat[:, j], self.pwm[:, j],
                           self.ref, self.active, dict(self.meta))


def sim_origin(flight: RealFlight, model: CF2X = DEFAULT_MODEL) -> np.ndarray:
    """The translation from the simulation's frame to the flight's, m (see the module notes)."""
    if not flight.starts_on_ground():
        raise ConfigError(f"{flight.name}: the drone is not at rest before its first setpoint; "
                          "replay needs a flight that starts on the ground")
    rest = flight.rest_position()
    return np.array([rest[0], rest[1], rest[2] - model.collision_half_height])


def _setpoints(stream: SetpointStream, origin: np.ndarray) -> list[Setpoint]:
    stop = Setpoint(mode=Mode.STOP)
    rel = (stream.pos - origin).tolist()
    yaw = np.degrees(stream.yaw).tolist()
    return [Setpoint(pos=tuple(rel[i]), yaw_deg=yaw[i]) if stream.active[i] else stop
            for i in range(len(stream.t))]


def _at_rest(models: Sequence[CF2X], yaw: float) -> DroneState:
    s = DroneState.at_rest(len(models))
    s.pos[:, 2] = [m.collision_half_height for m in models]
    s.quat[:] = (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    return s


def replay_setpoints(
    stream: SetpointStream,
    models: Sequence[CF2X] = (DEFAULT_MODEL,),
    origin: Sequence[float] = (0.0, 0.0, 0.0),
    yaw0: float = 0.0,
    controller: str = "pid",
    gains: MellingerGains = FIRMWARE_DEFAULTS,
    aero: AeroOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
    ticks_per_step: int = TICKS_PER_STEP,
    effects: Sequence[Effects] | None = None,
    vbat: np.ndarray | None = None,
    pos_error: np.ndarray | None = None,
    vel_error: np.ndarray | None = None,
    att_error: np.ndarray | None = None,
) -> ReplayTrace:
    """Fly ``stream`` from rest on the floor with each of ``models``; sample at its times.

    ``origin`` (m) translates the simulation's frame into the stream's (:func:`sim_origin`),
    ``yaw0`` rad is the drone's heading at rest, ``controller`` ``pid`` (firmware defaults) or
    ``mellinger`` (with ``gains``).  ``progress(done, total)`` is called now and then.
    ``ticks_per_step`` 2 flies a 2 ms physics step instead (the earlier fast path).
    ``effects`` (one per model, :mod:`cfrl.sim.effects`) are simulated between the
    controller and the rotors, with the real flight's battery voltage ``vbat`` (T,) V at the
    stream's times when given (else each one's battery model); ``pwm`` then holds the ratios
    the firmware would write (what a real flight logs as ``motor.m*``).  ``pos_error`` (T, 3)
    m and ``vel_error`` (T, 3) m/s at the stream's times are added to the position and
    velocity the controllers see, and ``att_error`` (T, 4) quaternions rotate the attitude
    they see (a real flight's own estimate error, :mod:`cfrl.realdata.estimate_error`;
    :meth:`ClosedLoop.command`).
    """
    if not models:
        raise ConfigError("replay needs at least one model")
    org = np.asarray(origin, dtype=float).reshape(3)
    first, last = stream.window
    t = stream.t
    dt = ticks_per_step * TICK_S
    t_start = float(t[first])
    t_end = min(float(t[last - 1]) + TAIL_S, float(t[-1]))
    steps = max(1, int(math.ceil((t_end - t_start) / dt)) + 1)
    sps = _setpoints(stream, org)
    # the stream's row in force at each step: the last sample at or before the step's time
    rows = np.searchsorted(t, t_start + np.arange(steps) * dt + 1e-9, side="right") - 1
    rows = np.clip(rows, first, len(t) - 1)
    loop = ClosedLoop(len(models), controller, gains, list(models), aero, ticks_per_step)
    loop.set_state(_at_rest(models, yaw0))

    def setpoint(k: int) -> Setpoint:
        if progress is not None and k % 500 == 0:
            progress(k, steps)
        return sps[rows[k]]

    effs = list(effects) if effects is not None else [NONE] * len(models)
    if len(effs) != len(models):
        raise ConfigError("replay needs one set of effects per model")
    err = None
    if pos_error is not None or vel_error is not None or att_error is not None:
        pe, ve = (None if e is None else np.nan_to_num(np.asarray(e, dtype=float).reshape(len(t), 3))
                  for e in (pos_error, vel_error))
        err = (pe, ve, None if att_error is None else _unit_rows(att_error, len(t)))
    if any(e.any for e in effs) or err is not None:
        rec = _run_with_effects(loop, steps, setpoint, effs, list(models), rows, vbat, dt, err)
    else:
        rec = loop.run(steps, setpoint)
    loop.close()
    pos, vel, quat, pwm = rec.pos, rec.vel, rec.quat, rec.pwm
    # sample the flight at the stream's times (the state at the step nearest each)
    idx = np.clip(np.rint((t - t_start) / dt).astype(int), 0, steps - 1)
    out_pos, out_vel, out_quat, out_pwm = pos[idx], vel[idx], quat[idx], pwm[idx]
    before = t < t_start
    out_pos[before] = pos[0]
    out_vel[before] = 0.0
    out_quat[before] = quat[0]
    out_pwm[before] = 0.0
    return ReplayTrace(t=t.copy(), pos=out_pos + org, vel=out_vel, quat=out_quat, pwm=out_pwm,
                       ref=stream.pos.copy(), active=stream.active.copy(),
                       meta={"controller": controller, "models": [m.name for m in models],
                             "aero": {"ground_effect": bool(aero and aero.ground_effect),
                                      "drag": bool(aero and aero.drag)},
                             "physics_step_s": dt})


def _unit_rows(att: np.ndarray, n: int) -> np.ndarray:
    """Quaternions (n, 4), normalised; a missing (non-finite or zero) one is no rotation."""
    q = np.asarray(att, dtype=float).reshape(n, 4).copy()
    norm = np.linalg.norm(q, axis=1)
    bad = ~np.isfinite(norm) | (norm < 1e-9)
    q[bad] = (0.0, 0.0, 0.0, 1.0)
    norm[bad] = 1.0
    return q / norm[:, None]


def _run_with_effects(loop: ClosedLoop, steps: int, setpoint: Callable[[int], Setpoint],
                      effs: list[Effects], models: list[CF2X], rows: np.ndarray,
                      vbat: np.ndarray | None, dt: float,
                      err: tuple[np.ndarray | None, ...] | None = None) -> Recording:
    """The kernel's steps with the effects between its command and its physics (and the
    controllers seeing the state with ``err`` = (position, velocity, attitude) errors at the
    stream's rows when given)."""
    n = loop.n
    fx = EffectsStep(loop, models, effs)
    rec = Recording(np.empty((steps, n, 3)), np.empty((steps, n, 3)), np.empty((steps, n, 4)),
                    np.empty((steps, n, 3)), np.empty((steps, n, 4)))
    for k in range(steps):
        s = loop.state()
        rec.pos[k], rec.vel[k], rec.quat[k], rec.omega[k] = s.pos, s.vel, s.quat, s.omega
        if err is None:
            u = loop.command(setpoint(k))
        else:
            pe, ve, ae = (None if e is None else np.broadcast_to(e[rows[k]], (n, e.shape[1]))
                          for e in err)
            u = loop.command(setpoint(k), pe, ve, ae)
        volts = np.full(n, float(vbat[rows[k]])) if vbat is not None else None
        ratio, _ = fx.step(u, volts, t_s=k * dt)
        rec.pwm[k] = ratio
    return rec


def replay_flight(flight: RealFlight, models: Sequence[CF2X] = (DEFAULT_MODEL,), controller: str = "pid",
                  gains: MellingerGains = FIRMWARE_DEFAULTS, aero: AeroOptions | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  ticks_per_step: int = TICKS_PER_STEP,
                  effects: Sequence[Effects] | None = None,
                  estimate_error: bool = False) -> ReplayTrace:
    """:func:`replay_setpoints` of a real flight's setpoints from where it stood, with its
    logged battery voltage for the effects that need one; with ``estimate_error`` the
    controllers also see the flight's own estimate error (its logged onboard estimate less its
    truth: position, velocity and attitude, :mod:`cfrl.realdata.estimate_error`), as the real
    controller saw it."""
    org = sim_origin(flight, models[0] if models else DEFAULT_MODEL)
    err = logged_estimate_error(flight) if estimate_error else None
    return replay_setpoints(flight.setpoint, models, org, flight.initial_yaw(), controller, gains,
                            aero, progress, ticks_per_step, effects, flight.vbat,
                            *((err.pos, err.vel, err.att) if err is not None else ()))


