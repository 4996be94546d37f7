"""The state estimate's error: a slowly wandering position offset, batched over drones.

On the five shared real flights the Crazyflie's own position estimate (``stateEstimate.x/y/z``)
differs from the motion-capture truth by an offset that wanders slowly: after aligning the
estimate's 0–40 ms lag away, x and y are off by 11–29 mm RMS with a correlation time of
0.5–2 s (on one flight 12–14 s), z by 0.6–1.4 mm on the PID flights and 8 mm on the Mellinger
trefoil (``bench/estimator_error.py``, ``bench/results/estimator_error.json``).  The
controller holds the *estimate* on the setpoint, so the true drone strays by that offset: a
tracking error that a simulated controller reading the true state does not make.

Each drone's offset is a first-order Gauss–Markov process per axis (stationary standard
deviation ``sd_xy_m``/``sd_z_m``, correlation time ``tau_s``), the discrete form
x[k+1] = a·x[k] + √(1 − a²)·sd·w[k] with a = exp(−dt/τ) and w white unit noise, started from
its stationary distribution.  A drone's sequence depends only on (seed, its id), so two
copies of one drone flown with different gains see the same estimate error.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cfrl.errors import ConfigError


@dataclass(frozen=True)
class EstimatorError:
    """One drone's estimate error: RMS offset m along x and y, along z, correlation time s."""

    sd_xy_m: float = 0.0
    sd_z_m: float = 0.0
    tau_s: float = 1.0

    def __post_init__(self) -> None:
        if not (self.sd_xy_m >= 0 and self.sd_z_m >= 0):
            raise ConfigError("estimator error standard deviations must be >= 0")
        if not self.tau_s > 0:
            raise ConfigError("estimator error correlation time must be positive")

    @property
    def any(self) -> bool:
        return self.sd_xy_m > 0 or self.sd_z_m > 0


NONE = EstimatorError()


def wander(errors: Sequence[EstimatorError], ids: Sequence[int], seed: int, steps: int,
           dt: float) -> np.ndarray:
    """The position offsets (steps, N, 3) m of N drones over ``steps`` steps of ``dt`` s:
    drone i is ``errors[i]`` with the sequence of id ``ids[i]`` (see the module notes)."""
    n = len(errors)
    if len(ids) != n:
        raise ConfigError("one id per drone")
    out = np.zeros((steps, n, 3))
    keys = sorted({(int(k), e) for k, e in zip(ids, errors, strict=True) if e.any},
                  key=lambda ke: (ke[0], ke[1].sd_xy_m, ke[1].sd_z_m, ke[1].tau_s))
    if not keys or steps < 1:
        return out
    # every distinct drone's unit white noise from its own stream, then one recursion for all
    w = np.stack([np.random.default_rng([int(seed), k]).standard_normal((steps, 3)) for k, _ in keys],
                 axis=1)
    a = np.array([np.exp(-dt / e.tau_s) for _, e in keys])[:, None]
    b = np.sqrt(1.0 - a * a)
    x = np.empty_like(w)
    x[0] = w[0]  # the stationary start
    for k in range(1, steps):
        x[k] = a * x[k - 1] + b * w[k]
    x *= np.array([[e.sd_xy_m, e.sd_xy_m, e.sd_z_m] for _, e in keys])
    col = {ke: j for j, ke in enumerate(keys)}
    for i, ke in enumerate(zip(ids, errors, strict=True)):
        if ke[1].any:
            out[:, i] = x[:, col[(int(ke[0]), ke[1])]]
    return out
