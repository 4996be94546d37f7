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
read from it before the flight, and holds while the integral stays inside the firmware's
``i_range`` clamp (it does for any sensible trajectory: a few centimetre-seconds).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PositionLoopGains:
    """The Mellinger position-loop gains that shape the setpoints (firmware units: N/m,
    N·s/m, N/(m·s), kg)."""

    kp_xy: float
    kd_xy: float
    ki_xy: float
    kp_z: float
    kd_z: float
    ki_z: float
    mass: float

    @classmethod
    def from_params(cls, values: dict[str, float]) -> PositionLoopGains:
        """From ``{"ctrlMel.kp_xy": …}`` as pulled from the drone."""
        g = {k.split(".", 1)[1]: float(v) for k, v in values.items() if k.startswith("ctrlMel.")}
        gains = cls(g["kp_xy"], g["kd_xy"], g["ki_xy"], g["kp_z"], g["kd_z"], g["ki_z"], g["mass"])
        if gains.kp_xy <= 0 or gains.kp_z <= 0:
            raise ValueError("setpoint shaping needs kp_xy > 0 and kp_z > 0")
        return gains


@dataclass
class SetpointShaper:
    """Turns (p_ref, v_ref, a_ref) into a position-only setpoint with the feed-forward folded
    in; call :meth:`shape` once per setpoint sent, ``dt`` s apart."""

    gains: PositionLoopGains
    dt: float
    _integral: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def shape(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """The position setpoint, m, for reference ``pos`` m, ``vel`` m/s, ``acc`` m/s²."""
        g = self.gains
        kp = np.array([g.kp_xy, g.kp_xy, g.kp_z])
        kd = np.array([g.kd_xy, g.kd_xy, g.kd_z])
        ki = np.array([g.ki_xy, g.ki_xy, g.ki_z])
        force = kd * np.asarray(vel, dtype=float) + g.mass * np.asarray(acc, dtype=float)
        # kp·u + ki·(I + u·dt) = force, with I the integral of u so far (the firmware updates
        # its integrator before using it).
        u = (force - ki * self._integral) / (kp + ki * self.dt)
        self._integral = self._integral + u * self.dt
        return np.asarray(pos, dtype=float) + u

    @property
    def offset_integral(self) -> np.ndarray:
        """∫u dt so far, m·s (what the firmware's integrators hold on top of their own)."""
        return self._integral.copy()
