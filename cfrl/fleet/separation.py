"""The pre-flight separation check: where a fleet's drones plan to be, before any takes off.

Each drone's plan is what :func:`cfrl.flight.trajectory.fly` makes of its trajectory moved to
where the drone flies it, in the world frame (as the fleet flight moves it), in three phases:

- **before** the shared start: it stands at its ``initial_position``, climbs straight up there
  to the trajectory's start altitude, flies straight to the trajectory's start and holds there
  until every drone has arrived (the start line);
- **during** the trajectory: every drone starts it at one shared instant, so two drones are
  compared at the same time into it, sampled every :data:`SAMPLE_S`;
- **after** it: it holds the trajectory's end, descends straight down there and stands.

Take-offs and landings are not started together (each drone's link, preflight and climb take
their own time), so there is no common clock for them: a drone may still stand on the floor,
or already hold its start, for as long as the others take.  So each drone's climb and approach
(sampled every :data:`SAMPLE_M`) is compared with every other drone's two waiting places
before the start (where it stands, where it holds the start), and each drone's descent with
the other's places after it (the end it holds, the floor where it landed).  Between those
waits, the separation guard watches the estimates in flight.  SI units: m, s.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

SAMPLE_S = 0.01
"""Spacing of the sampled trajectories, s (at the fleet's speeds, under a centimetre apart)."""
SAMPLE_M = 0.005
"""Spacing of the sampled climbs, approaches and descents, m."""


@dataclass(frozen=True)
class PlannedPath:
    """One drone's plan in the world frame (see the module), m and s."""

    name: str
    ground: np.ndarray
    """Where it stands before its take-off, (3,) m."""
    t: np.ndarray
    """Times into the trajectory, s, shared by every drone (the shared start)."""
    during: np.ndarray
    """The trajectory at :attr:`t`, (len(t), 3) m."""
    climb: np.ndarray
    """The take-off climb and the approach to the start, (n, 3) m, on no common clock."""
    descent: np.ndarray
    """The landing from the trajectory's end, (n, 3) m, on no common clock."""

    @property
    def waits_before(self) -> np.ndarray:
        """Where it waits before the shared start: standing, holding the start, (2, 3) m."""
        return np.stack([self.ground, self.during[0]])

    @property
    def waits_after(self) -> np.ndarray:
        """Where it waits after the trajectory: holding its end, landed under it, (2, 3) m."""
        return np.stack([self.during[-1], self.descent[-1]])


@dataclass(frozen=True)
class Conflict:
    """Two drones whose plans come closer than the minimum separation."""

    a: str
    b: str
    distance_m: float
    where: str
    """In words: standing, taking off, T s into the trajectory, landing."""


def _line(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    n = max(2, int(np.ceil(float(np.linalg.norm(q - p)) / SAMPLE_M)) + 1)
    return p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)


def planned_path(name: str, ground: Sequence[float], traj_world: object, duration_s: float
                 ) -> PlannedPath:
    """The plan of a drone standing at ``ground`` (m, world) that flies ``traj_world`` (a
    trajectory whose ``sample(t)`` gives world positions, m) for ``duration_s`` s."""
    t = np.linspace(0.0, duration_s, max(2, int(np.ceil(duration_s / SAMPLE_S)) + 1))
    during = np.asarray(traj_world.sample(t)[0], dtype=float)  # type: ignore[attr-defined]
    g = np.asarray(ground, dtype=float)
    start, end = during[0], during[-1]
    top = np.array([g[0], g[1], start[2]])
    climb = np.concatenate([_line(g, top), _line(top, start)])
    descent = _line(end, np.array([end[0], end[1], g[2]]))
    return PlannedPath(name, g, t, during, climb, descent)


def _near(moving: np.ndarray, waits: np.ndarray) -> float:
    """The least distance between any point of ``moving`` and any of ``waits``, m."""
    return float(np.min(np.linalg.norm(moving[:, None, :] - waits[None, :, :], axis=2)))


def _phases(a: PlannedPath, b: PlannedPath, what: str) -> list[tuple[float, str]]:
    """The pair's least distance in each phase, m, in flight order, with its words."""
    during, t = _gap(a, b)
    return [(float(np.linalg.norm(a.ground - b.ground)), "standing at their initial positions"),
            (min(_near(a.climb, b.waits_before), _near(b.climb, a.waits_before)),
             f"taking off to the {what}'s start"),
            (during, f"at {t:.2f} s into the {what}"),
            (min(_near(a.descent, b.waits_after), _near(b.descent, a.waits_after)),
             f"landing after the {what}")]


def _gap(a: PlannedPath, b: PlannedPath) -> tuple[float, float]:
    """The least distance between two drones at the same time into the trajectory, m, and when, s."""
    n = min(len(a.t), len(b.t))
    gap = np.linalg.norm(a.during[:n] - b.during[:n], axis=1)
    k = int(np.argmin(gap))
    return float(gap[k]), float(a.t[k])


def conflicts(paths: Sequence[PlannedPath], min_m: float, what: str = "trajectory") -> list[Conflict]:
    """Every pair (in the given order) whose plans come closer than ``min_m`` m (0: none
    checked), each named once, at its first phase that does."""
    out: list[Conflict] = []
    if min_m <= 0:
        return out
    for a, b in itertools.combinations(paths, 2):
        for d, where in _phases(a, b, what):
            if d < min_m:
                out.append(Conflict(a.name, b.name, d, where))
                break
    return out


def closest_planned(paths: Sequence[PlannedPath]) -> float | None:
    """The least planned distance between two drones over the phases, m (None for fewer
    than two)."""
    ds = [min(d for d, _ in _phases(a, b, "")) for a, b in itertools.combinations(paths, 2)]
    return min(ds) if ds else None


__all__ = ["Conflict", "PlannedPath", "closest_planned", "conflicts", "planned_path"]
