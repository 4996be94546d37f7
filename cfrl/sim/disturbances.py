"""Wind disturbances as world-frame force schedules, usable on either physics backend.

A schedule says which force (N, world frame, z up) pushes the drone at each moment of an
episode (t in s from its start).  Three kinds, as in the report's robustness study:

- :class:`StepDisturbance`: a constant force from ``start_s`` to the end of the episode (the
  report's evaluation disturbance);
- :class:`PulseDisturbance`: a constant force for ``duration_s`` from ``start_s``;
- :class:`SwitchingDisturbance`: a force of fixed magnitude whose axis changes every
  ``switch_every_s`` (the report's training disturbance: X, then Z, then XYZ, switched every
  few iterations), either in the given order or at random with a seed.

An axis is ``x``, ``y``, ``z`` or ``xyz``; ``xyz`` is the diagonal (1, 1, 1)/√3, so that the
magnitude is the force's norm on every axis and the panels of a sweep compare like with like.
A negative magnitude pushes the opposite way.

Every schedule reduces to piecewise-constant :class:`Segment` s (:meth:`segments`), and
:func:`force_at` evaluates those with the same half-open rule ``start <= t < start + duration``
that the hover env applies to its ``ForceStep`` s, so a schedule and its conversion agree at
every instant, boundaries included.  :func:`apply` sets a physics' ``external_force`` from a
schedule, which is all either backend needs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from cfrl.errors import ConfigError

AXES: tuple[str, ...] = ("x", "y", "z", "xyz")
ORDERS: tuple[str, ...] = ("random", "given")
MAX_MAGNITUDE_N = 1.0
"""Largest force a schedule may apply, N: the simulated Crazyflie's wind option has the same
limit, and it is already 3.8 times the CF2X's weight (0.027 kg · 9.81 m/s² = 0.265 N)."""

_DIRECTIONS = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "xyz": (1.0 / math.sqrt(3.0),) * 3,
}


def direction(axis: str) -> np.ndarray:
    """The unit vector (3,) of ``axis`` in the world frame."""
    try:
        return np.array(_DIRECTIONS[axis])
    except KeyError:
        raise ConfigError(f"unknown disturbance axis {axis!r}; choose from {', '.join(AXES)}") from None


def parse_axes(text: str | Sequence[str]) -> tuple[str, ...]:
    """Axes from ``"x,z,xyz"`` (or a sequence of names); unknown or repeated names are refused."""
    names = [a.strip().lower() for a in (text.split(",") if isinstance(text, str) else text)]
    names = [a for a in names if a]
    if not names:
        raise ConfigError("give at least one disturbance axis (x, y, z or xyz)")
    for a in names:
        direction(a)
    if len(set(names)) != len(names):
        raise ConfigError(f"disturbance axes repeat: {','.join(names)}")
    return tuple(names)


def _check_magnitude(m: float) -> None:
    if not (isinstance(m, int | float) and math.isfinite(m) and abs(m) <= MAX_MAGNITUDE_N):
        raise ConfigError(f"disturbance magnitude {m!r} N: must be finite and within ±{MAX_MAGNITUDE_N:g} N")


def _check_time(name: str, v: float, positive: bool) -> None:
    ok = isinstance(v, int | float) and math.isfinite(v) and (v > 0 if positive else v >= 0)
    if not ok:
        raise ConfigError(f"{name} must be {'> 0' if positive else '>= 0'} s, got {v!r}")


@dataclass(frozen=True)
class Segment:
    """A constant world-frame force ``force_n`` (N) for ``start_s <= t < start_s + duration_s``."""

    start_s: float
    duration_s: float
    force_n: tuple[float, float, float]


class Disturbance(Protocol):
    """What every schedule offers."""

    kind: str

    def segments(self, horizon_s: float) -> tuple[Segment, ...]:
        """Piecewise-constant pieces covering ``[0, horizon_s)``, s; zero-force gaps omitted."""
        ...

    def to_dict(self) -> dict[str, Any]: ...


def _force(axis: str, magnitude_n: float) -> tuple[float, float, float]:
    v = direction(axis) * magnitude_n
    return (float(v[0]), float(v[1]), float(v[2]))


def _clip(start_s: float, end_s: float, horizon_s: float, force: tuple[float, float, float]
          ) -> tuple[Segment, ...]:
    end = min(end_s, horizon_s)
    if end <= start_s or not any(force):
        return ()
    return (Segment(start_s, end - start_s, force),)


@dataclass(frozen=True)
class StepDisturbance:
    """A constant force of ``magnitude_n`` (N) along ``axis`` from ``start_s`` (s) on."""

    axis: str
    magnitude_n: float
    start_s: float = 0.0
    kind = "step"

    def __post_init__(self) -> None:
        direction(self.axis)
        _check_magnitude(self.magnitude_n)
        _check_time("start_s", self.start_s, positive=False)

    def segments(self, horizon_s: float) -> tuple[Segment, ...]:
        return _clip(self.start_s, horizon_s, horizon_s, _force(self.axis, self.magnitude_n))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "axis": self.axis, "magnitude_n": self.magnitude_n,
                "start_s": self.start_s}


@dataclass(frozen=True)
class PulseDisturbance:
    """A constant force of ``magnitude_n`` (N) along ``axis`` for ``duration_s`` from ``start_s`` (s)."""

    axis: str
    magnitude_n: float
    start_s: float
    duration_s: float
    kind = "pulse"

    def __post_init__(self) -> None:
        direction(self.axis)
        _check_magnitude(self.magnitude_n)
        _check_time("start_s", self.start_s, positive=False)
        _check_time("duration_s", self.duration_s, positive=True)

    def segments(self, horizon_s: float) -> tuple[Segment, ...]:
        return _clip(self.start_s, self.start_s + self.duration_s, horizon_s,
                     _force(self.axis, self.magnitude_n))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "axis": self.axis, "magnitude_n": self.magnitude_n,
                "start_s": self.start_s, "duration_s": self.duration_s}


@dataclass(frozen=True)
class SwitchingDisturbance:
    """A force of ``magnitude_n`` (N) whose axis changes every ``switch_every_s`` (s).

    ``order="given"`` cycles through ``axes`` as listed (x, z, xyz, x, z, …, the report's
    figure); ``order="random"`` starts on a random axis and at every switch moves to one of
    the *other* axes, drawn uniformly by a generator seeded with ``seed`` (so the same seed
    gives the same sequence, and every switch really changes the direction).
    """

    magnitude_n: float
    axes: tuple[str, ...] = ("x", "z", "xyz")
    switch_every_s: float = 1.0
    order: str = "random"
    seed: int = 0
    kind = "switching"

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", parse_axes(self.axes))
        _check_magnitude(self.magnitude_n)
        _check_time("switch_every_s", self.switch_every_s, positive=True)
        if self.order not in ORDERS:
            raise ConfigError(f"switching order {self.order!r}: choose {' or '.join(ORDERS)}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"switching seed must be a non-negative integer, got {self.seed!r}")

    @classmethod
    def every_control_steps(cls, magnitude_n: float, k: int, control_hz: float,
                            **kw: Any) -> SwitchingDisturbance:
        """Switch every ``k`` control periods of a loop running at ``control_hz`` (Hz)."""
        if not isinstance(k, int) or k < 1:
            raise ConfigError(f"switch every K control steps needs K >= 1, got {k!r}")
        if not (math.isfinite(control_hz) and control_hz > 0):
            raise ConfigError(f"control rate must be positive, got {control_hz!r} Hz")
        return cls(magnitude_n=magnitude_n, switch_every_s=k / control_hz, **kw)

    def axis_sequence(self, count: int) -> tuple[str, ...]:
        """The axes of the first ``count`` intervals."""
        if self.order == "given":
            return tuple(self.axes[i % len(self.axes)] for i in range(count))
        rng = np.random.default_rng(self.seed)
        out: list[str] = []
        for _ in range(count):
            choices = [a for a in self.axes if not out or a != out[-1]] or list(self.axes)
            out.append(choices[int(rng.integers(len(choices)))])
        return tuple(out)

    def segments(self, horizon_s: float) -> tuple[Segment, ...]:
        if horizon_s <= 0:
            return ()
        count = int(math.ceil(horizon_s / self.switch_every_s))
        seq = self.axis_sequence(count)
        out: list[Segment] = []
        i = 0
        while i < count:
            j = i + 1
            while j < count and seq[j] == seq[i]:  # one segment per run of the same axis
                j += 1
            # boundaries as k·T exactly, and durations as their differences, so that
            # start + duration lands on the next start bit for bit: no gap, no overlap
            start, end = i * self.switch_every_s, j * self.switch_every_s
            out.extend(_clip(start, end, horizon_s, _force(seq[i], self.magnitude_n)))
            i = j
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "magnitude_n": self.magnitude_n, "axes": list(self.axes),
                "switch_every_s": self.switch_every_s, "order": self.order, "seed": self.seed}


KINDS: tuple[str, ...] = ("step", "pulse", "switching")


def from_dict(d: dict[str, Any]) -> Disturbance:
    """The inverse of ``to_dict`` (as recorded in a manifest)."""
    kind = d.get("kind")
    kw = {k: v for k, v in d.items() if k != "kind"}
    try:
        if kind == "step":
            return StepDisturbance(**kw)
        if kind == "pulse":
            return PulseDisturbance(**kw)
        if kind == "switching":
            kw["axes"] = tuple(kw.get("axes", ("x", "z", "xyz")))
            return SwitchingDisturbance(**kw)
    except TypeError as exc:
        raise ConfigError(f"bad {kind} disturbance {d!r}: {exc}") from None
    raise ConfigError(f"unknown disturbance kind {kind!r}; choose from {', '.join(KINDS)}")


def evaluate(segments: Sequence[Segment], t: float | np.ndarray) -> np.ndarray:
    """Force (…, 3), N, of ``segments`` at times ``t`` (s; a scalar or any array shape).
    Overlapping segments add up."""
    tt = np.asarray(t, dtype=float)
    f = np.zeros((*tt.shape, 3))
    for s in segments:
        on = (tt >= s.start_s) & (tt < s.start_s + s.duration_s)
        f[on] += s.force_n
    return f


def force_at(d: Disturbance, t: float | np.ndarray) -> np.ndarray:
    """World-frame force (…, 3), N, of schedule ``d`` at episode times ``t`` (s)."""
    tt = np.asarray(t, dtype=float)
    if tt.size and not np.isfinite(tt).all():
        raise ConfigError("disturbance times must be finite")
    horizon = float(tt.max()) + 1.0 if tt.size else 0.0
    return evaluate(d.segments(max(horizon, 0.0)), tt)


def apply(phys: Any, d: Disturbance | None, t: float) -> None:
    """Set ``phys.external_force`` (a :class:`~cfrl.sim.backend.Physics`, every drone the same)
    to the force of ``d`` at episode time ``t`` (s); None clears it."""
    f = np.zeros(3) if d is None else force_at(d, t)
    phys.external_force = np.tile(f, (phys.n, 1))
