"""The high-level commander's planner: smooth 7th-order polynomial moves (``planner.c``).

Every planned move (take-off, landing, go-to) is one polynomial per axis (x, y, z, yaw) of degree 7
from the current state to the goal over the duration, with position, velocity and
acceleration matched at both ends and zero jerk there, as the firmware plans them.  Past its
end a move holds the goal at rest.  Body rates along the move come from differential
flatness (thrust direction from the acceleration, rates from the jerk), as the firmware's
trajectory evaluation does.  Uploaded trajectories (:mod:`cfrl.firmware.pptraj`) are flown
the same way.

States: IDLE (stopped: the high-level commander outputs the all-zero setpoint), FLYING,
LANDING (becomes IDLE when the landing move ends, so the motors stop), DISABLED (produces no
setpoint).  SI units: m, m/s, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from cfrl.model import GRAVITY


class PlanState(IntEnum):
    IDLE = 0
    FLYING = 1
    LANDING = 3
    DISABLED = 4


def _boundary_solver() -> np.ndarray:
    # rows: p, v·T, a·T², j·T³ at τ = 1 as functions of c4..c7 (τ^4..τ^7)
    m = np.empty((4, 4))
    for deriv in range(4):
        for col, k in enumerate(range(4, 8)):
            m[deriv, col] = math.perm(k, deriv)
    return np.linalg.inv(m)


_SOLVE = _boundary_solver()


@dataclass(frozen=True)
class Move:
    """One planned move: coefficients (4 axes × 8, normalised time) over ``duration`` s."""

    coeffs: np.ndarray
    duration: float
    t_begin: float

    @classmethod
    @np.errstate(invalid="ignore", over="ignore")  # a received NaN/inf flows on, as in C
    def plan(cls, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray,
             v1: np.ndarray, a1: np.ndarray, duration: float, t_begin: float) -> Move:
        """Move from (p0, v0, a0) to (p1, v1, a1); arrays of 4 (x, y, z, yaw), SI units."""
        t = max(float(duration), 1e-3)  # a zero duration would divide by zero
        c = np.zeros((4, 8))
        c[:, 0] = p0
        c[:, 1] = v0 * t
        c[:, 2] = 0.5 * a0 * t * t
        # residuals at τ = 1 of the known low-order part, for p, v·T, a·T², j·T³
        low = np.stack([
            c[:, 0] + c[:, 1] + c[:, 2],
            c[:, 1] + 2.0 * c[:, 2],
            2.0 * c[:, 2],
            np.zeros(4),
        ], axis=1)
        target = np.stack([p1, v1 * t, a1 * t * t, np.zeros(4)], axis=1)
        c[:, 4:] = (target - low) @ _SOLVE.T
        return cls(coeffs=c, duration=t, t_begin=float(t_begin))

    def finished(self, t: float) -> bool:
        return t - self.t_begin >= self.duration

    @np.errstate(invalid="ignore", over="ignore")
    def eval(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration, jerk (each 4: x, y, z, yaw) at time ``t``."""
        tau = (t - self.t_begin) / self.duration
        if tau >= 1.0:
            p = self.coeffs.sum(axis=1)
            z = np.zeros(4)
            return p, z, z.copy(), z.copy()
        tau = max(tau, 0.0)
        out = []
        for deriv in range(4):
            # d^n/dτ^n of τ^k is k!/(k-n)! τ^(k-n); then chain rule for t = τ·T
            basis = np.array([math.perm(k, deriv) * tau ** (k - deriv) if k >= deriv else 0.0
                              for k in range(8)])
            out.append((self.coeffs @ basis) / self.duration ** deriv)
        return out[0], out[1], out[2], out[3]


@dataclass
class TrajPoint:
    """A planner output: position m, velocity m/s, acceleration m/s², yaw rad, body rates
    rad/s (x, y, z)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: float
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    jerk: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """m/s³ (``setpoint_t.jerk``, which the Lee reads)."""


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, the same products and differences (np.cross's generic
    path costs ~100 µs on 3-vectors; this runs every trajectory tick)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def flat_rates(acc: np.ndarray, jerk: np.ndarray, yaw: float, yaw_rate: float) -> np.ndarray:
    """Body rates (rad/s) that follow ``acc`` / ``jerk`` (world, m/s², m/s³) at ``yaw``."""
    thrust = acc + np.array([0.0, 0.0, GRAVITY])
    norm = float(np.linalg.norm(thrust))
    if norm < 1e-6:
        return np.zeros(3)
    zb = thrust / norm
    xc = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # NaN for ±inf, as cosf (math.cos raises)
    yb = _cross3(zb, xc)
    yb /= max(float(np.linalg.norm(yb)), 1e-9)
    xb = _cross3(yb, zb)
    h = (jerk - float(zb @ jerk) * zb) / norm
    return np.array([-float(h @ yb), float(h @ xb), yaw_rate * float(zb[2])])


def normalize_angle(a: float) -> float:
    """Angle wrapped into (−π, π]; NaN for ±inf or NaN, as the firmware's ``fmodf``."""
    if not math.isfinite(a):
        return math.nan
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


class Planner:
    """``planner.c``: one current move (a planned :class:`Move` or an uploaded trajectory,
    anything with ``eval(t)`` and ``finished(t)``) and the state machine around it."""

    def __init__(self) -> None:
        self.state = PlanState.IDLE
        self.move: Any = None

    def stop(self) -> None:
        self.state = PlanState.IDLE

    def disable(self) -> None:
        self.state = PlanState.DISABLED

    @property
    def stopped(self) -> bool:
        return self.state == PlanState.IDLE

    @property
    def disabled(self) -> bool:
        return self.state == PlanState.DISABLED

    def finished(self, t: float) -> bool:
        return self.move is None or self.move.finished(t)

    def current(self, t: float) -> TrajPoint | None:
        """The setpoint at ``t`` while flying or landing, else None."""
        if self.state not in (PlanState.FLYING, PlanState.LANDING) or self.move is None:
            return None
        if self.state == PlanState.LANDING and self.move.finished(t):
            self.state = PlanState.IDLE
        p, v, a, j = self.move.eval(t)
        return TrajPoint(pos=p[:3], vel=v[:3], acc=a[:3], yaw=float(p[3]),
                         omega=flat_rates(a[:3], j[:3], float(p[3]), float(v[3])), jerk=j[:3])

    def _vertical(self, pos: np.ndarray, yaw: float, height: float, goal_yaw: float,
                  duration: float, t: float) -> Move:
        start = normalize_angle(yaw)
        end = start + normalize_angle(normalize_angle(goal_yaw) - start)
        p0 = np.array([pos[0], pos[1], pos[2], start])
        p1 = np.array([pos[0], pos[1], height, end])
        z = np.zeros(4)
        return Move.plan(p0, z, z, p1, z, z, duration, t)

    def takeoff(self, pos: np.ndarray, yaw: float, height: float, goal_yaw: float,
                duration: float, t: float) -> int:
        """Plan a take-off; 1 (refused) unless stopped, as the firmware."""
        if self.state != PlanState.IDLE:
            return 1
        self.move = self._vertical(pos, yaw, height, goal_yaw, duration, t)
        self.state = PlanState.FLYING
        return 0

    def land(self, pos: np.ndarray, yaw: float, height: float, goal_yaw: float,
             duration: float, t: float) -> int:
        """Plan a landing; 1 (refused) while already landing."""
        if self.state == PlanState.LANDING:
            return 1
        self.move = self._vertical(pos, yaw, height, goal_yaw, duration, t)
        self.state = PlanState.LANDING
        return 0

    def start_trajectory(self, traj: Any) -> int:
        """Fly an uploaded trajectory (:mod:`cfrl.firmware.pptraj`), from any state, as
        ``plan_start_trajectory`` does."""
        self.move = traj
        self.state = PlanState.FLYING
        return 0

    def go_to(self, start: TrajPoint, relative: bool, linear: bool, goal: np.ndarray,
              goal_yaw: float, duration: float, t: float) -> int:
        """Plan a go-to from ``start`` (the current setpoint or state)."""
        if relative:
            goal = goal + start.pos
            goal_yaw += start.yaw
        cur = normalize_angle(start.yaw)
        delta = normalize_angle(normalize_angle(goal_yaw) - cur)
        d = max(float(duration), 1e-3)
        p0 = np.array([*start.pos, cur])
        p1 = np.array([*goal, cur + delta])
        if linear:
            v = np.array([*((goal - start.pos) / d), delta / d])
            z = np.zeros(4)
            self.move = Move.plan(p0, v, z, p1, v, z, duration, t)
        else:
            v0 = np.array([*start.vel, float(start.omega[2])])
            a0 = np.array([*start.acc, 0.0])
            z = np.zeros(4)
            self.move = Move.plan(p0, v0, a0, p1, z, z, duration, t)
        self.state = PlanState.FLYING
        return 0
