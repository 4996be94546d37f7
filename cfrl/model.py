"""Physical constants of the Crazyflie 2.x (CF2X) quadrotor.

One frozen dataclass is the only source of these numbers; the physics backends, the
controllers and the RL envs all read them from here.  Values follow the CF2X model used by
the report's simulations (gym-pybullet-drones ``cf2x.urdf``).  Everything is SI: kg, m, s,
N, rad; rotor speeds are in RPM because the published coefficients are.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

GRAVITY = 9.81
"""Gravity magnitude used by the firmware (``GRAVITY_MAGNITUDE``), m/s²."""


@dataclass(frozen=True)
class CF2X:
    """A Crazyflie 2.x airframe.

    Motor order follows Bitcraze: M1 front-right, M2 rear-right, M3 rear-left, M4 front-left,
    body frame x forward, y left, z up.  M1 and M3 spin counter-clockwise seen from above.
    """

    mass: float = 0.027
    """Take-off mass, kg."""
    arm: float = 0.0397
    """Distance from the centre to each motor axis, m."""
    kf: float = 3.16e-10
    """Thrust coefficient: thrust = kf · rpm², N/RPM²."""
    km: float = 7.94e-12
    """Drag-torque coefficient: torque = km · rpm², N·m/RPM²."""
    thrust2weight: float = 2.25
    """Maximum total thrust over weight."""
    ixx: float = 1.4e-5
    """Moment of inertia about body x, kg·m²."""
    iyy: float = 1.4e-5
    """Moment of inertia about body y, kg·m²."""
    izz: float = 2.17e-5
    """Moment of inertia about body z, kg·m²."""
    ground_effect_coeff: float = 11.36859
    """Ground-effect coefficient (dimensionless)."""
    prop_radius: float = 2.31348e-2
    """Propeller radius, m."""
    drag_xy: float = 9.1785e-7
    """Rotor drag coefficient in the body xy plane, kg/rad."""
    drag_z: float = 10.311e-7
    """Rotor drag coefficient along body z, kg/rad."""
    pwm2rpm_scale: float = 0.2685
    """Slope of the firmware PWM (0–65535) to rotor RPM map, RPM per PWM count."""
    pwm2rpm_const: float = 4070.3
    """Offset of the PWM to RPM map, RPM (applies when the PWM is above zero)."""
    motor_tau: float = 0.0
    """First-order motor time constant, s (0: the rotor follows its command at once)."""
    collision_half_height: float = 0.01
    """Half-height of the collision box, m: the body's z when resting on the ground."""
    name: str = "cf2x"
    """Name of the model, recorded with every result that used it."""

    @property
    def hover_rpm(self) -> float:
        """Rotor speed at which four rotors carry the weight, RPM."""
        return math.sqrt(self.mass * GRAVITY / (4.0 * self.kf))

    @property
    def max_rpm(self) -> float:
        """Rotor speed at full thrust (thrust2weight · weight), RPM."""
        return math.sqrt(self.thrust2weight * self.mass * GRAVITY / (4.0 * self.kf))

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Principal moments of inertia (Ixx, Iyy, Izz), kg·m²."""
        return (self.ixx, self.iyy, self.izz)

    def replace(self, **changes: float | str) -> CF2X:
        """Return a copy with some constants changed (e.g. a calibrated model)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, float | str]:
        """All constants by field name."""
        return dataclasses.asdict(self)


DEFAULT_MODEL = CF2X()
