"""The interface both physics backends implement, and a factory."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from cfrl.errors import ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.sim.aero import AeroOptions
from cfrl.sim.state import DroneState

BACKENDS = ("pybullet", "numpy")


class Physics(Protocol):
    """N drones stepped together at a fixed ``dt`` (s).

    ``step`` takes motor PWM counts (N, 4) and advances ``dt``.  ``external_force`` is a
    world-frame force (N, 3) in newtons (wind) held until changed.
    """

    n: int
    dt: float
    model: CF2X
    time: float
    external_force: np.ndarray

    def reset(self, state: DroneState) -> None: ...

    def step(self, pwm: np.ndarray) -> None: ...

    def state(self) -> DroneState: ...

    def truth(self) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
        """Drone 0 as plain lists: (position m, velocity m/s, quaternion xyzw, body rates
        rad/s, rotor speeds RPM)."""
        ...

    def close(self) -> None: ...


def make_physics(
    backend: str = "numpy",
    n: int = 1,
    dt: float = 0.002,
    model: CF2X = DEFAULT_MODEL,
    aero: AeroOptions | None = None,
    gui: bool = False,
) -> Physics:
    """Build a backend by name: ``numpy`` (batched, fast) or ``pybullet`` (reference)."""
    aero = aero or AeroOptions()
    if backend == "numpy":
        from cfrl.sim.numpy_backend import NumpyPhysics

        return NumpyPhysics(n=n, dt=dt, model=model, aero=aero)
    if backend == "pybullet":
        from cfrl.sim.pybullet_backend import PybulletPhysics

        if n != 1:
            raise ConfigError("the pybullet backend simulates one drone; use numpy for batches")
        return PybulletPhysics(dt=dt, model=model, aero=aero, gui=gui)
    raise ConfigError(f"unknown physics backend {backend!r}; choose one of {', '.join(BACKENDS)}")
