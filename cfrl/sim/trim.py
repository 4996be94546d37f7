"""Feed-forward from a model: the controller parameters that hold a drone in the air with no
steady-state error.

The firmware's Mellinger (``controller_mellinger.c``) commands ``massThrust · F_des·z_B``
counts with ``F_des.z = mass·(a_z + g) + kp_z·e_z + kd_z·ė_z + ki_z·∫e_z`` (N): in a steady
hover the position terms are what is left after the feed-forward ``massThrust · mass · g``,
so a drone that needs another command to carry its weight sags (or climbs) until
``kp_z · e_z`` makes up the difference, with the integrator capped at ``ki_z · i_range_z``
(0.02 N at the defaults, far too little for a drone whose rotors are weaker than the firmware
assumes).  A lab fixes that by hand with ``ctrlMel.mass`` and ``ctrlMel.massThrust``; a
calibrated model knows the command the drone hovers at, so the values follow from it:

- ``mass`` = the airframe's own mass (kg), so the position gains keep acting in newtons on
  the real drone as the firmware's units intend;
- ``massThrust`` = ``hover command / (mass · g)``, the drone's own counts per newton at hover
  (with the 2025.12 cubic compensation and a thrust-curve model, thrust is proportional to
  the command below the cap, so this is the exact conversion, not only a secant);
- the PID's ``posCtlPid.thrustBase`` = the hover command (``position_controller_pid.c``:
  thrust = ``thrustScale · PID(vz) + thrustBase``).

The hover command is found through :class:`~cfrl.sim.effects.Actuator` itself (the firmware's
battery compensation of either generation, the battery sag of the model's battery at its
hover load, motor trim, the thrust curve) by bisection: the command on every motor whose mean
PWM seen by the rotor map carries the weight.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.control.gains import MellingerGains, validate
from cfrl.control.power import PWM_MAX, thrust_to_pwm
from cfrl.errors import ConfigError
from cfrl.model import CF2X, GRAVITY
from cfrl.sim.effects import Actuator, Effects
from cfrl.sim.models import NamedModel, effects_sha256, model_sha256

STEP_S = 0.001
"""The firmware's 1 kHz tick, s: one step of the actuator's voltage filter."""
PID_THRUST_BASE_MAX = 65535
"""``posCtlPid.thrustBase`` is a uint16."""


def steady_seen_pwm(u: np.ndarray, model: CF2X, effects: Effects, t_s: float = 0.0) -> np.ndarray:
    """The PWM (K, 4) the rotor map of each motor sees in steady hover for the command ``u``
    (K,) on every motor, ``t_s`` s into a flight: :class:`cfrl.sim.effects.Actuator` itself
    (compensation of either firmware generation, battery, trim, thrust curve) at the loaded
    battery voltage of the battery model (rest voltage less the load sag and the slow drop),
    with the firmware's filtered voltage settled on it."""
    u = np.atleast_1d(np.asarray(u, dtype=float))
    volts = effects.v_rest - effects.r_load * np.clip(u, 0.0, None) / 65536.0 - effects.drop_per_s * t_s
    act = Actuator([effects] * len(u), STEP_S, [model] * len(u))
    act.v_filtered = volts.copy()
    return act.step(np.repeat(u[:, None], 4, axis=1), volts)[1]


def hover_need(model: CF2X) -> float:
    """The PWM the model's rotor map needs for each rotor to carry a quarter of its weight."""
    return thrust_to_pwm(model.mass * GRAVITY / 4.0, model)


def hover_command(model: CF2X, effects: Effects, ceiling: float = PWM_MAX) -> float:
    """The steady command (PWM counts, the same on every motor, at most ``ceiling``) with
    which ``model`` hovers through ``effects``: the four motors' mean seen PWM at its hover
    need, by bisection on the actuator's steady output (monotonic in the command up to the
    cap); ``inf`` where even ``ceiling`` is too weak.  One drone of :func:`hover_commands`."""
    return float(hover_commands([model], [effects], ceiling)[0])


def hover_commands(models: Sequence[CF2X], effects: Sequence[Effects], ceiling: float = PWM_MAX,
                   t_s: float = 0.0) -> np.ndarray:
    """:func:`hover_command` of many drones at once (K,), each its own airframe and effects
    (one batched :class:`~cfrl.sim.effects.Actuator`), ``t_s`` s into a flight; ``inf`` for a
    drone that ``ceiling`` cannot hold in the air."""
    k = len(models)
    need = np.array([hover_need(m) for m in models])
    v_rest = np.array([e.v_rest for e in effects])
    r_load = np.array([e.r_load for e in effects])
    drop = np.array([e.drop_per_s for e in effects])

    def mean_seen(c: np.ndarray) -> np.ndarray:
        volts = v_rest - r_load * np.clip(c, 0.0, None) / 65536.0 - drop * t_s
        act = Actuator(list(effects), STEP_S, list(models))
        act.v_filtered = volts.copy()
        return act.step(np.repeat(c[:, None], 4, axis=1), volts)[1].mean(axis=1)

    lo, hi = np.zeros(k), np.full(k, float(ceiling))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        low = mean_seen(mid) < need
        lo, hi = np.where(low, mid, lo), np.where(low, hi, mid)
    out = 0.5 * (lo + hi)
    return np.where(mean_seen(np.full(k, float(ceiling))) < need, np.inf, out)


@dataclass(frozen=True)
class FeedForward:
    """What a model says the controllers' feed-forward must be (see the module notes)."""

    model: str
    model_sha256: str
    effects_sha256: str
    hover_command: float
    """PWM counts per motor that hold the drone in the air."""
    mass: float
    """``ctrlMel.mass``, kg: the airframe's mass."""
    mass_thrust: float
    """``ctrlMel.massThrust``, PWM counts per newton."""
    pid_thrust_base: int
    """``posCtlPid.thrustBase``, PWM counts."""

    def apply(self, gains: MellingerGains) -> MellingerGains:
        """``gains`` with this feed-forward (every other gain kept); validated."""
        return validate(dataclasses.replace(gains, mass=self.mass, massThrust=self.mass_thrust))

    def extra_params(self) -> dict[str, float]:
        """The firmware parameters beside ``ctrlMel`` that carry the feed-forward."""
        return {"posCtlPid.thrustBase": float(self.pid_thrust_base)}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def feed_forward(named: NamedModel) -> FeedForward:
    """The feed-forward of ``named`` through its effects; ConfigError where it cannot hover."""
    h = hover_command(named.model, named.effects)
    if not np.isfinite(h):
        raise ConfigError(f"{named.name} cannot hover: its rotors need more than full command "
                          "through the model's effects")
    mass = float(named.model.mass)
    return FeedForward(model=named.name, model_sha256=model_sha256(named.model),
                       effects_sha256=effects_sha256(named.effects), hover_command=float(h),
                       mass=mass, mass_thrust=float(h / (mass * GRAVITY)),
                       pid_thrust_base=int(min(round(h), PID_THRUST_BASE_MAX)))
