"""The report's helix flown by every member of a population, in one numpy batch.

The Mellinger on the kernel (:class:`~cfrl.sim.kernel.ClosedLoop`), each member with its own
gain set, airframe and identified effects between controller and rotors
(:func:`cfrl.sim.population.run`), and the controllers on the members' drawn estimate errors.
``cfrl gains check`` and the population evaluation ``cfrl tune --sim --randomize`` records
(:mod:`cfrl.services.population`) judge gain sets on it.  SI units: m, s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cfrl.control.gains import MellingerGains
from cfrl.control.setpoint import Setpoint
from cfrl.control.trajectories import Helix
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.population import Population, run
from cfrl.sim.state import hover_state

UNSTABLE_M = 0.5
"""A member whose position error ever exceeds this on the helix (or turns non-finite) is
unstable: the helix's radius is 0.3 m, so 0.5 m is off the path altogether."""
TICKS_PER_STEP = 1
"""The firmware on a 1 ms physics step (as the replays): on a 2 ms step without motor lag the
Mellinger cannot hold a weak calibrated airframe (the kernel's finding)."""


@dataclass(frozen=True)
class HelixTest:
    """The report's helix (as ``cfrl tune --sim`` evaluates it): radius m, height m, s."""

    radius: float = 0.3
    height: float = 0.5
    duration: float = 10.0
    settle_s: float = 3.0
    """Hover at the helix's start first, not judged: a real flight takes off and hovers
    before its manoeuvre, and a weak airframe's integrators need seconds to carry its weight."""


EstimateErrors = Callable[[int, float], tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]]
"""``(steps, dt)`` → the members' (position, velocity, attitude) estimate errors over the flight
(arrays (steps, N, 3 / 3 / 4) or None), as :func:`cfrl.sim.population.run` takes them."""


def fly_helix(pop: Population, gains: list[MellingerGains],
              test: HelixTest = HelixTest(),
              errors: EstimateErrors | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each member flies the helix with its own gain set; (3D RMSE (N,) m, unstable (N,)).
    The controllers see the members' own drawn position wander
    (:meth:`~cfrl.sim.population.Population.estimate_error`), or ``errors`` when given."""
    n = len(pop)
    helix = Helix(radius=test.radius, height=test.height, duration=test.duration)
    loop = ClosedLoop(n, "mellinger", gains, pop.models, ticks_per_step=TICKS_PER_STEP)
    p0 = np.asarray(helix.sample(0.0)[0], dtype=float)
    st = hover_state(p0, pop.models[0], n)
    st.rpm[:] = np.reshape(np.asarray(loop.physics.params.hover_rpm), (-1, 1))
    loop.set_state(st)
    settle = int(round(test.settle_s / loop.dt))
    steps = settle + int(round(test.duration / loop.dt))
    ref_p, ref_v, ref_a = helix.sample(np.clip(np.arange(steps) * loop.dt - test.settle_s, 0.0, None))
    ref_v[:settle] = 0.0
    ref_a[:settle] = 0.0
    pe, ve, ae = (pop.estimate_error(steps, loop.dt), None, None) if errors is None \
        else errors(steps, loop.dt)
    rec = run(loop, steps, lambda k: Setpoint(pos=ref_p[k], vel=ref_v[k], acc=ref_a[k]), pop.effects,
              pop.models, pos_error=pe, vel_error=ve, att_error=ae)
    loop.close()
    err = np.linalg.norm(rec.pos[settle:] - ref_p[settle:, None, :], axis=2)
    with np.errstate(invalid="ignore"):
        unstable = ~np.all(np.isfinite(err), axis=0) | (np.nanmax(err, axis=0) > UNSTABLE_M)
        rmse = np.sqrt(np.nanmean(err**2, axis=0))
    return rmse, unstable
