"""Reference trajectories: position, velocity and acceleration at time t.

All in SI (m, m/s, m/s², s).  ``sample`` takes a float or an array of times and returns
arrays of shape (3,) or (len(t), 3).  Before t = 0 a trajectory holds its start; after its
duration it holds its end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

Sample = tuple[np.ndarray, np.ndarray, np.ndarray]


def _as_t(t: float | np.ndarray) -> tuple[np.ndarray, bool]:
    arr = np.asarray(t, dtype=float)
    return np.atleast_1d(arr), arr.ndim == 0


def _out(p: np.ndarray, v: np.ndarray, a: np.ndarray, scalar: bool) -> Sample:
    if scalar:
        return p[0], v[0], a[0]
    return p, v, a


@dataclass(frozen=True)
class Helix:
    """A helix at constant speed: ``turns`` turns of ``radius`` rising ``height``.

    It starts at ``center + (radius, 0, 0)`` at altitude ``z0`` and ends ``height`` higher.
    """

    radius: float = 0.3
    height: float = 0.5
    turns: float = 1.0
    duration: float = 10.0
    center: tuple[float, float] = (0.0, 0.0)
    z0: float = 0.5
    name: str = field(default="helix", init=False)

    @property
    def path_length(self) -> float:
        """Arc length, m."""
        return math.hypot(2 * math.pi * self.radius * self.turns, self.height)

    @property
    def speed(self) -> float:
        """Constant speed along the path, m/s."""
        return self.path_length / self.duration

    @classmethod
    def at_speed(cls, speed: float, **kw: float) -> Helix:
        """A helix flown at ``speed`` m/s (duration from the path length)."""
        probe = cls(**kw)
        if speed <= 0:
            raise ValueError("speed must be positive")
        return cls(**{**kw, "duration": probe.path_length / speed})

    def sample(self, t: float | np.ndarray) -> Sample:
        tt, scalar = _as_t(t)
        tc = np.clip(tt, 0.0, self.duration)
        moving = ((tt >= 0.0) & (tt <= self.duration)).astype(float)
        w = 2 * math.pi * self.turns / self.duration
        th = w * tc
        cx, cy = self.center
        p = np.stack([cx + self.radius * np.cos(th), cy + self.radius * np.sin(th),
                      self.z0 + self.height * tc / self.duration], axis=-1)
        v = np.stack([-self.radius * w * np.sin(th), self.radius * w * np.cos(th),
                      np.full_like(th, self.height / self.duration)], axis=-1) * moving[:, None]
        a = np.stack([-self.radius * w * w * np.cos(th), -self.radius * w * w * np.sin(th),
                      np.zeros_like(th)], axis=-1) * moving[:, None]
        return _out(p, v, a, scalar)


@dataclass(frozen=True)
class Circle:
    """A horizontal circle at constant speed at altitude ``z0`` (the report's training path)."""

    radius: float = 0.3
    turns: float = 1.0
    duration: float = 8.0
    center: tuple[float, float] = (0.0, 0.0)
    z0: float = 0.5
    name: str = field(default="circle", init=False)

    def sample(self, t: float | np.ndarray) -> Sample:
        h = Helix(radius=self.radius, height=0.0, turns=self.turns, duration=self.duration,
                  center=self.center, z0=self.z0)
        return h.sample(t)


@dataclass(frozen=True)
class Step:
    """A step of ``size`` m along ``axis`` (0 x, 1 y, 2 z) at ``t_step`` from ``start``."""

    start: tuple[float, float, float] = (0.0, 0.0, 0.5)
    axis: int = 2
    size: float = 0.5
    t_step: float = 1.0
    duration: float = 4.0
    name: str = field(default="step", init=False)

    def sample(self, t: float | np.ndarray) -> Sample:
        tt, scalar = _as_t(t)
        p = np.tile(np.asarray(self.start, dtype=float), (tt.size, 1))
        p[:, self.axis] += np.where(tt >= self.t_step, self.size, 0.0)
        z = np.zeros_like(p)
        return _out(p, z, z.copy(), scalar)


@dataclass(frozen=True)
class Hover:
    """Hold one point."""

    point: tuple[float, float, float] = (0.0, 0.0, 1.0)
    duration: float = 10.0
    name: str = field(default="hover", init=False)

    def sample(self, t: float | np.ndarray) -> Sample:
        tt, scalar = _as_t(t)
        p = np.tile(np.asarray(self.point, dtype=float), (tt.size, 1))
        z = np.zeros_like(p)
        return _out(p, z, z.copy(), scalar)


Trajectory = Helix | Circle | Step | Hover

AXES = {"x": 0, "y": 1, "z": 2}
