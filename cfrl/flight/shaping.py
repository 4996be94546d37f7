"""Feed-forward through position-only setpoints, for the Mellinger controller.

A position setpoint (CRTP generic type 7) carries no velocity or acceleration, so the
firmware's Mellinger sees the trajectory as a string of targets with zero velocity and lags
it: on the report's helix (0.3 m radius, 10 s a turn, firmware gains) the steady-state lag is
about 9 cm.  Full-state setpoints (type 6) carry the feed-forward, but not every firmware
decodes them, and cflib sends their rates in other units than the firmware reads.

The Mellinger's position loop is, per axis (``controller_mellinger.c``)::

    F = m·a_sp + kp·(p_sp − p) + kd·(v_sp − v) + ki·∫(p_sp − p) dt

With the trajectory's own velocity and acceleration as feed-forward, ``F_ff = m·a_ref +
kp·(p_ref − p) + kd·(v_ref − v) + ki·∫(p_ref − p)``.  A position-only setpoint
``p_sp = p_ref + u`` gives the same force when ``kp·u + ki·∫u = kd·v_ref + m·a_ref``; this
module solves that for ``u`` step by step (the running integral mirrors the firmware's), so
the drone flies as if it had received the feed-forward.  It needs the gains the drone runs,
read from it before the flight, and takes the per-axis gains and the integrator clamp from
the controller's own position loop (:func:`cfrl.control.mellinger.position_loop_axes`).  Where
the running integral would pass the firmware's ``i_range`` clamp the integrator holds there
and the proportional term makes up the rest (any sensible trajectory stays well inside it: a
few centimetre-seconds against 0.4 m·s on z).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from cfrl.control.gains import GROUP, MellingerGains, from_mapping
from cfrl.control.mellinger import position_loop_axes

_NEEDED = ("kp_xy", "kd_xy", "ki_xy", "i_range_xy", "kp_z", "kd_z", "ki_z", "i_range_z", "mass")


@dataclass(frozen=True)
class PositionLoopGains(MellingerGains):
    """The Mellinger gains the drone runs (firmware units, as :class:`MellingerGains`), for
    shaping: its position loop must have kp > 0, the shaper divides by it."""

    def __post_init__(self) -> None:
        if self.kp_xy <= 0 or self.kp_z <= 0:
            raise ValueError("setpoint shaping needs kp_xy > 0 and kp_z > 0")

    @classmethod
    def from_params(cls, values: Mapping[str, float]) -> PositionLoopGains:
        """From ``{"ctrlMel.kp_xy": …}`` as pulled from the drone (other groups ignored),
        parsed and bounds-checked as every gain set is (:func:`cfrl.control.gains.from_mapping`);
        the position loop's gains and the mass must be among them."""
        mel = {k: v for k, v in values.items() if k.startswith(GROUP + ".")}
        missing = [n for n in _NEEDED if f"{GROUP}.{n}" not in mel]
        if missing:
            raise ValueError(f"setpoint shaping needs {', '.join(f'{GROUP}.{n}' for n in missing)}")
        return cls(**from_mapping(mel).to_dict())


@dataclass
class SetpointShaper:
    """Turns (p_ref, v_ref, a_ref) into a position-only setpoint with the feed-forward folded
    in; call :meth:`shape` once per setpoint sent, ``dt`` s apart."""

    gains: MellingerGains
    dt: float
    _integral: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def shape(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """The position setpoint, m, for reference ``pos`` m, ``vel`` m/s, ``acc`` m/s²."""
        kp, kd, ki, i_range = (np.asarray(a, dtype=float) for a in position_loop_axes(self.gains))
        force = kd * np.asarray(vel, dtype=float) + self.gains.mass * np.asarray(acc, dtype=float)
        # kp·u + ki·(I + u·dt) = force, with I the integral of u so far (the firmware updates
        # its integrator before using it) ...
        u = (force - ki * self._integral) / (kp + ki * self.dt)
        integral = self._integral + u * self.dt
        # ... unless that integral passes the firmware's clamp: there the integrator holds
        # ±i_range and kp alone must make up the rest, kp·u + ki·(±i_range) = force.
        clamped = np.abs(integral) > i_range
        if clamped.any():
            held = np.clip(integral, -i_range, i_range)
            u = np.where(clamped, (force - ki * held) / kp, u)
            integral = np.where(clamped, held, integral)
        self._integral = integral
        return np.asarray(pos, dtype=float) + u

    @property
    def offset_integral(self) -> np.ndarray:
        """∫u dt so far, m·s, clamped as the firmware clamps its integrators (what they hold
        on top of their own)."""
        return self._integral.copy()
