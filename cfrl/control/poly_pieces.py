"""A smooth trajectory as the high-level commander's uploadable pieces (``pptraj.c`` poly4d).

Each piece is a polynomial in t (seconds from the piece's start) per axis, 8 coefficients
(t⁰…t⁷), as the firmware's trajectory memory holds them.  The pieces here are quintic Hermite
segments: each matches the trajectory's position, velocity and acceleration at both of its
ends, so joined pieces are continuous in all three (the Mellinger takes velocity and
acceleration feed-forward from the planner), and the two top coefficients stay zero.  Yaw is
held at 0 rad, as the streamed flights hold it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cfrl.errors import ConfigError

PIECE_BYTES = 33 * 4
"""One poly4d piece in the trajectory memory: 4 × 8 float32 coefficients and the duration."""
MEMORY_BYTES = 4096
"""The firmware's trajectory memory (``crtp_commander_high_level.c``)."""
MAX_PIECES = MEMORY_BYTES // PIECE_BYTES
PIECE_S = 0.5
"""Preferred piece length, s: a quintic over half a second of the report's 10 s helix misses
it by nanometres; longer trajectories use fewer, longer pieces up to :data:`MAX_PIECES`."""
FIT_TOL_M = 1e-3
"""The pieces may depart from the trajectory by this much at most, m, or are refused."""

Sampler = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Piece:
    """One poly4d piece: ``duration_s`` s, ``coeffs`` (4, 8) for x, y, z (m) and yaw (rad)."""

    duration_s: float
    coeffs: np.ndarray


def _quintic(p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray, v1: np.ndarray,
             a1: np.ndarray, T: float) -> np.ndarray:
    """(3, 8) coefficients of the quintic per axis with the given end states over ``T`` s."""
    m = np.array([[T**3, T**4, T**5],
                  [3 * T**2, 4 * T**3, 5 * T**4],
                  [6 * T, 12 * T**2, 20 * T**3]])
    rhs = np.stack([p1 - (p0 + v0 * T + 0.5 * a0 * T**2), v1 - (v0 + a0 * T), a1 - a0])
    high = np.linalg.solve(m, rhs)  # (3 unknowns, 3 axes)
    c = np.zeros((3, 8))
    c[:, 0], c[:, 1], c[:, 2] = p0, v0, 0.5 * a0
    c[:, 3:6] = high.T
    return c


def evaluate(pieces: list[Piece], t: np.ndarray) -> np.ndarray:
    """Position (N, 3) m of the pieces at times ``t`` s from their start (the last point held)."""
    t = np.asarray(t, dtype=float)
    starts = np.concatenate([[0.0], np.cumsum([p.duration_s for p in pieces])])
    out = np.empty((len(t), 3))
    for i, ti in enumerate(t):
        k = int(np.clip(np.searchsorted(starts, ti, side="right") - 1, 0, len(pieces) - 1))
        tau = float(np.clip(ti - starts[k], 0.0, pieces[k].duration_s))
        out[i] = pieces[k].coeffs[:3] @ (tau ** np.arange(8))
    return out


def fit_pieces(sample: Sampler, duration_s: float, what: str) -> tuple[list[Piece], float]:
    """Pieces for ``sample`` (t s → pos, vel, acc, each (N, 3)) over [0, ``duration_s``], and
    their largest departure from it, m (checked on 40 points per piece).

    ConfigError when the trajectory does not fit the memory within :data:`FIT_TOL_M`: too long
    or too fast for :data:`MAX_PIECES` pieces."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"{what}: a trajectory to upload needs a positive duration, got {duration_s!r}")
    n = min(MAX_PIECES, max(1, math.ceil(duration_s / PIECE_S - 1e-9)))
    knots = np.linspace(0.0, duration_s, n + 1)
    pos, vel, acc = (np.asarray(a, dtype=float).reshape(-1, 3) for a in sample(knots))
    pieces = []
    for k in range(n):
        T = float(knots[k + 1] - knots[k])
        c = np.zeros((4, 8))
        c[:3] = _quintic(pos[k], vel[k], acc[k], pos[k + 1], vel[k + 1], acc[k + 1], T)
        pieces.append(Piece(T, c))
    # the piece ends match by construction: check between them, where a quintic can depart
    t = np.linspace(0.0, duration_s, 40 * n + 1)
    err = float(np.max(np.linalg.norm(evaluate(pieces, t) - np.asarray(sample(t)[0]).reshape(-1, 3),
                                      axis=1)))
    if err > FIT_TOL_M:
        raise ConfigError(f"{what} does not fit the drone's trajectory memory: {n} pieces depart "
                          f"from it by {1000 * err:.1f} mm (at most {1000 * FIT_TOL_M:g} mm); "
                          "fly it slower or shorter, or stream it (without --uploaded)")
    return pieces, err


__all__ = ["FIT_TOL_M", "MAX_PIECES", "PIECE_BYTES", "Piece", "evaluate", "fit_pieces"]
