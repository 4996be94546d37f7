"""Population members that fly the real drone's own logged estimate errors.

``cfrl gains check --real-errors``: instead of the drawn position wander
(:class:`cfrl.sim.estimator.EstimatorError`), member i of a population flies a stretch of real
flight i mod k's logged estimate error (:mod:`cfrl.realdata.estimate_error`: position,
velocity and attitude, the mount offset removed), from a seeded start inside that flight's
manoeuvre window; member 0, the nominal model, flies none (as the drawn population's own
rule).  Both sets of an evaluation fly each member with the same error.  The k flights are the
five shared ones (:data:`FLIGHTS`) or the lab's own NanoBench CSVs (``--flight``); each is
recorded by file name and the sha256 of its bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.errors import CfrlError, ConfigError
from cfrl.realdata import SHORT_NAMES, judged_window, load_flight, shared_flight
from cfrl.realdata.estimate_error import LoggedError, logged_estimate_error
from cfrl.realdata.nanobench import FORMAT as NANOBENCH

FLIGHTS = ("circle", "helix", "circle_fast", "helix_fast", "trefoil")
"""The shared flights the errors come from by default, in member order."""


@dataclass(frozen=True)
class ErrorFlight:
    """A flight whose logged estimate error members fly: ``name`` (a shared flight's short
    name, else the file name), ``file`` (file name), ``sha256`` (of the file's bytes), its
    times ``t`` (T,) s, ``error`` and ``idx`` the indices of its manoeuvre window."""

    name: str
    file: str
    sha256: str
    t: np.ndarray
    error: LoggedError
    idx: np.ndarray

    def record(self) -> dict[str, str]:
        """What a summary records of the flight."""
        return {"flight": self.name, "file": self.file, "sha256": self.sha256}


def error_flight(path: str | Path, name: str | None = None) -> ErrorFlight:
    """The NanoBench CSV at ``path`` ready to lend its logged estimate error; a one-line
    ConfigError naming the file when it is missing, not a NanoBench flight, or has no onboard
    estimate beside its motion-capture truth."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"real flight {p}: no such file")
    try:
        fl = load_flight(p, NANOBENCH)
        err = logged_estimate_error(fl)
        idx = np.flatnonzero(judged_window(fl, "manoeuvre").mask)
    except CfrlError as exc:
        msg = " ".join(str(exc).split())
        raise ConfigError(msg if str(p) in msg else f"real flight {p}: {msg}") from exc
    return ErrorFlight(name=name or p.name, file=p.name, sha256=fl.sha256, t=fl.t, error=err, idx=idx)


def error_flights(paths: Sequence[str | Path] | None = None) -> list[ErrorFlight]:
    """The flights ``paths`` in order, or the shared :data:`FLIGHTS` (by short name) when
    none are given (a ConfigError when those are not found, :func:`cfrl.realdata.shared_flight`)."""
    if paths:
        return [error_flight(p) for p in paths]
    return [error_flight(shared_flight(SHORT_NAMES[s]), s) for s in FLIGHTS]


def real_estimate_errors(n: int, seed: int, copies: int = 2,
                         flights: Sequence[str | Path] | None = None
                         ) -> tuple[Any, list[dict[str, Any]], list[dict[str, str]]]:
    """``(errors, origin, used)``: ``errors(steps, dt)`` gives the (position, velocity,
    attitude) errors (steps, copies·n, 3 / 3 / 4) of ``copies`` stacked copies of an n-member
    population (:meth:`~cfrl.sim.population.Population.twice` for two), and fills ``origin``
    with where each member's error came from (flight, file, sha256, start s); ``used`` names
    each flight (:meth:`ErrorFlight.record`).  ``flights``: NanoBench CSVs to take the errors
    from instead of the shared flights (:func:`error_flights`)."""
    src = error_flights(flights)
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
            f = src[i % len(src)]
            t, e, idx = f.t, f.error, f.idx
            # a start that keeps the whole flight inside the manoeuvre where the window allows
            t0 = float(rng.uniform(t[idx[0]], max(t[idx[0]], t[idx[-1]] - span)))
            rows = np.clip(np.searchsorted(t, t0 + np.arange(steps) * dt, side="right") - 1, 0, len(t) - 1)
            for c in range(copies):
                j = c * n + i
                pe[:, j], ve[:, j], ae[:, j] = e.pos[rows], e.vel[rows], e.att[rows]
            origin.append({"member": i, **f.record(), "start_s": t0 - float(t[0])})
        return pe, ve, ae

    return errors, origin, [f.record() for f in src]
