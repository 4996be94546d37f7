"""The one effects-aware physics step: command → actuator → drag → kernel step.

Every fast path that flies a drone with its identified effects (:mod:`cfrl.sim.effects`)
steps through :class:`EffectsStep`: the gain-set population runs (:func:`cfrl.sim.population.
run`), the replays of real flights (:mod:`cfrl.sim.replay`), the tuning flights
(:mod:`cfrl.rl.tune.env`) and the hover populations (:class:`~cfrl.sim.effects_batch.EffectsLoop`, closed-loop
and low-level).  One step of N drones:

1. the controller's command u (N, 4) PWM, non-finite values made finite (a diverged drone
   must not poison the batch);
2. the battery's loaded voltage: given (a real flight's log), else each drone's battery model
   at its flight time (:meth:`~cfrl.sim.effects.Actuator.battery_model`);
3. the actuator: the firmware's compensation, the battery's sag, the per-motor trim, the
   thrust curve (:meth:`~cfrl.sim.effects.Actuator.step`);
4. the external force: what the caller asks for (wind, a push) plus each drone's linear drag
   −m·k·v on its current velocity;
5. the kernel's physics with the PWM the rotors see.

The simulated Crazyflie (:mod:`cfrl.firmware`) flies the same actuator and drag per drone on
plain floats (:func:`effects_one`), because it runs at 1 kHz of wall time where numpy
on four numbers costs more than the arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from cfrl.model import CF2X
from cfrl.sim.effects import FW_FILTER_START_V, Actuator, Effects, drag_force

if TYPE_CHECKING:
    # not imported at run time: the simulated Crazyflie imports this module for effects_one,
    # and the kernel would load numba (about a second) into every sim:// drone's start
    from cfrl.sim.kernel import ClosedLoop

PhysicsStep = Callable[[np.ndarray | None, np.ndarray], object]
"""The kernel's physics step: (external force (N, 3) N or None for as before, PWM (N, 4))."""


def finite(x: np.ndarray) -> np.ndarray:
    """A float copy of ``x`` with NaN as 0 and ±inf as the largest floats: ``np.nan_to_num``,
    which costs three passes and a type lookup even on finite arrays (a fifth of a population
    evaluation's time at n = 2, three calls per physics step); finite ones take one check."""
    a = np.array(x, dtype=float)
    if not np.isfinite(a).all():
        np.nan_to_num(a, copy=False)
    return a


class EffectsStep:
    """Each drone's effects between its command and the physics of a kernel (see the module).

    ``physics`` is the kernel's physics step (default ``loop.step`` without a controller).
    State kept per drone: the actuator's filtered battery voltage (``act.v_filtered``, V), the
    last command (``u_last``, PWM: the battery model's load) and the flight time
    (``flight_t``, s: the battery model's drop)."""

    def __init__(self, loop: ClosedLoop, models: Sequence[CF2X], effects: Sequence[Effects],
                 physics: PhysicsStep | None = None, v_filtered: np.ndarray | None = None) -> None:
        self.loop = loop
        self.dt = loop.dt
        self._physics = physics or (lambda force, pwm: loop.step(None, force, pwm))
        self.u_last = np.zeros((loop.n, 4))
        self.flight_t = np.zeros(loop.n)
        self.members(models, effects, np.full(loop.n, FW_FILTER_START_V) if v_filtered is None
                     else v_filtered)

    def members(self, models: Sequence[CF2X], effects: Sequence[Effects], v_filtered: np.ndarray) -> None:
        """Fly these members from now on (one per drone), the battery filter at ``v_filtered`` V."""
        self.models, self.effects = list(models), list(effects)
        self.act = Actuator(self.effects, self.dt, self.models)  # models: a thrust curve's map
        self.act.v_filtered = np.array(v_filtered, dtype=float)
        self.any_effects = any(e.any for e in self.effects)
        self.drag_k = np.array([e.drag_k for e in self.effects], dtype=float)
        self.mass = np.array([m.mass for m in self.models], dtype=float)

    def battery_volts(self, t_s: float | np.ndarray | None = None) -> np.ndarray:
        """Each drone's loaded battery voltage (N,) V at flight time ``t_s`` s (default: each
        drone's own), under the load of its last command."""
        return self.act.battery_model(self.u_last, self.flight_t if t_s is None else t_s)

    def step(self, u: np.ndarray, vbat: np.ndarray | None = None, force: np.ndarray | None = None,
             t_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One physics step with command ``u`` (N, 4) PWM: the battery at ``vbat`` (N,) V when
        given, else its model at flight time ``t_s`` s (default: each drone's own); ``force``
        (N, 3) N the external force asked for before drag (None: none).  Returns (the ratios
        the firmware writes, the PWM the rotors see), both (N, 4), and the command made finite
        as ``u_last``."""
        u = finite(u)
        volts = vbat if vbat is not None else self.battery_volts(t_s)
        ratio, seen = self.act.step(u, volts)
        self.u_last = u
        total = force
        if self.drag_k.any():
            drag = drag_force(self.loop.state().vel, 1.0, self.drag_k) * self.mass[:, None]
            total = drag if total is None else total + drag
        self._physics(None if total is None else finite(total), finite(seen))
        self.flight_t = self.flight_t + self.dt
        return ratio, seen

    def reset(self, rows: np.ndarray) -> None:
        """Drones ``rows`` (bool (N,)) start a new flight: power-on battery filter, no load."""
        rows = np.asarray(rows, dtype=bool)
        self.act.v_filtered[rows] = FW_FILTER_START_V
        self.u_last[rows] = 0.0
        self.flight_t[rows] = 0.0


def effects_one(act: Actuator, effects: Effects, model: CF2X, pwm: Sequence[float], vbat: float,
                vel: Sequence[float], base_force: Sequence[float]) -> tuple[list[float], list[float] | None]:
    """One drone on plain floats (the simulated Crazyflie's 1 kHz loop): ``act`` (its own
    actuator, or its motor-override one) turns ``pwm`` at battery ``vbat`` V into what the
    rotors see; returns that and the external force, ``base_force`` N plus the drag −m·k·v of
    ``effects`` on ``vel`` m/s (None without drag: the force stays as it was)."""
    _, seen = act.step_one(pwm, vbat)
    if not effects.drag_k:
        return seen, None
    k = -model.mass * effects.drag_k  # as drag_force: −m·k·v
    return seen, [float(base_force[i]) + k * vel[i] for i in range(3)]
