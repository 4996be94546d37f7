"""Population members that fly the real drone's own logged estimate errors.

``cfrl gains check --real-errors``: instead of the drawn position wander
(:class:`cfrl.sim.estimator.EstimatorError`), member i of a population flies a stretch of shared
real flight i mod 5's logged estimate error (:mod:`cfrl.realdata.estimate_error`: position,
velocity and attitude, the mount offset removed), from a seeded start inside that flight's
manoeuvre window; member 0, the nominal model, flies none (as the drawn population's own
rule).  Both sets of an evaluation fly each member with the same error.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cfrl.realdata import SHORT_NAMES, judged_window, load_flight, shared_flight
from cfrl.realdata.estimate_error import logged_estimate_error

FLIGHTS = ("circle", "helix", "circle_fast", "helix_fast", "trefoil")
"""The shared flights the errors come from, in member order."""


def real_estimate_errors(n: int, seed: int, copies: int = 2) -> tuple[Any, list[dict[str, Any]]]:
    """``(errors, origin)``: ``errors(steps, dt)`` gives the (position, velocity, attitude)
    errors (steps, copies·n, 3 / 3 / 4) of ``copies`` stacked copies of an n-member population
    (:meth:`~cfrl.sim.population.Population.twice` for two), and fills ``origin`` with where
    each member's error came from (flight, start s).  A ConfigError when the shared flights
    are not found (:func:`cfrl.realdata.shared_flight`)."""
    flights = []
    for short in FLIGHTS:
        fl = load_flight(shared_flight(SHORT_NAMES[short]))
        idx = np.flatnonzero(judged_window(fl, "manoeuvre").mask)
        flights.append((short, fl.t, logged_estimate_error(fl), idx))
    origin: list[dict[str, Any]] = []

    def errors(steps: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng(seed)
        pe = np.zeros((steps, copies * n, 3))
        ve = np.zeros_like(pe)
        ae = np.zeros((steps, copies * n, 4))
        ae[..., 3] = 1.0
        span = steps * dt
        origin.clear()
        for i in range(1, n):
            short, t, e, idx = flights[i % len(flights)]
            # a start that keeps the whole flight inside the manoeuvre where the window allows
            t0 = float(rng.uniform(t[idx[0]], max(t[idx[0]], t[idx[-1]] - span)))
            rows = np.clip(np.searchsorted(t, t0 + np.arange(steps) * dt, side="right") - 1, 0, len(t) - 1)
            for c in range(copies):
                j = c * n + i
                pe[:, j], ve[:, j], ae[:, j] = e.pos[rows], e.vel[rows], e.att[rows]
            origin.append({"member": i, "flight": short, "start_s": t0 - float(t[0])})
        return pe, ve, ae

    return errors, origin
