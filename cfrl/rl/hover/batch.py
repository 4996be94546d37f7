"""N hover/navigation episodes stepped together on the batched numpy physics.

This is the one implementation of the task's dynamics: :class:`~cfrl.rl.hover.env.HoverEnv`
runs it with N = 1 (the gymnasium env the checkers see) and
:class:`~cfrl.rl.hover.vec_env.HoverVecEnv` with N > 1 (what fast training uses), so the two
cannot drift apart.

How an action is executed (``HoverEnvConfig.approach``):

- ``closed-loop``: Δ = action_scale · a (m).  The Mellinger flies to the position setpoint
  pos + Δ at 500 Hz; every control period (50 Hz) the step checks whether the drone is within
  ``reach_tol_m`` of it and ends there, or after ``step_timeout_s`` (a setpoint lower than
  ``min_setpoint_z_m`` is raised to it: a drone resting on the floor cannot reach one there).
  A drone of the batch that has arrived is frozen (physics and controller state restored)
  while the others finish, so a batched step is exactly N independent steps.
  With ``climb_below_m`` a drone lower than that climbs straight up (Δ's horizontal part
  dropped; so for ``discrete`` and ``open-loop`` too).
- ``discrete``: the same, with Δ one of the motion primitives (stay, ±x, ±y, ±z) times the scale.
- ``open-loop``: the same setpoint, but the controller runs for exactly one control period and
  nobody checks where the drone got to (with ``open_loop_zoh`` its motor commands are computed
  once and held through the period instead).
- ``pure-rl``: the action is the four motor commands, PWM = hover · (1 + pwm_span · a), held for
  one control period.

Reward (the report's equation): r = −‖pos + Δ − target‖² with pos the position when the action
was taken; for ``pure-rl``, which commands no Δ, pos + Δ is where the drone got to.  Leaving the
``bound_m`` ball round the target or tilting past ``max_tilt_rad`` terminates the episode with
``crash_penalty`` subtracted.
"""

from __future__ import annotations

import math

import numpy as np

from cfrl.control.power import thrust_to_pwm
from cfrl.control.setpoint import Setpoint
from cfrl.errors import ConfigError
from cfrl.geometry import rpy_from_quat
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.rl.common.registry import resolve_gains
from cfrl.rl.hover.config import PRIMITIVES, HoverEnvConfig
from cfrl.sim.backend import Physics
from cfrl.sim.kernel import ClosedLoop, Snapshot
from cfrl.sim.state import DroneState

TICKS_PER_STEP = 2
"""Firmware ticks per physics step for the default airframe (2 ms, what the shipped policies
were trained on); another model flies the firmware's 1 ms loop, as the tuning flights do
(:class:`~cfrl.rl.tune.config.TuneEnvConfig`): the 2 ms scheme does not fly a weaker thrust
map (``tests/sim/test_kernel.py``)."""
OBS_LIMIT = np.array([100.0] * 3 + [np.pi] * 3 + [100.0] * 3 + [1000.0] * 3, dtype=np.float32)
"""Bounds of the observation (m, rad, m/s, rad/s), far outside any episode's termination
limits; observations are clipped to them so a tumbling drone still yields a valid one."""


def action_dim(approach: str) -> int:
    """Length of a continuous action (4 motor commands for pure-rl, else Δx, Δy, Δz)."""
    return 4 if approach == "pure-rl" else 3


def observe(state: DroneState) -> np.ndarray:
    """The 12-D observations (N, 12) float32 of ``state`` (layout ``OBSERVATION_LAYOUT``)."""
    obs = np.concatenate([state.pos, rpy_from_quat(state.quat), state.vel, state.omega], axis=1)
    return np.clip(obs, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)


def climb_first(delta: np.ndarray, z: np.ndarray, below_m: float) -> np.ndarray:
    """``delta`` (n, 3), m, with the horizontal part dropped for drones lower than
    ``below_m`` (z (n,), m; see ``HoverEnvConfig.climb_below_m``); 0 leaves it as it is."""
    if below_m <= 0.0:
        return delta
    out = np.array(delta, dtype=float)
    out[np.asarray(z) < below_m, :2] = 0.0
    return out


class HoverBatch:
    """``n`` independent hover episodes on one batched physics and one batched controller."""

    def __init__(self, cfg: HoverEnvConfig, n: int = 1, seed: int | None = None,
                 model: CF2X = DEFAULT_MODEL) -> None:
        if n < 1:
            raise ConfigError("a hover batch needs at least one drone")
        self.cfg = cfg
        self.n = n
        self.model = model
        self.rng = np.random.default_rng(seed)
        self.gains_id, gains, self.gains_sha256 = resolve_gains(cfg.gains)
        ticks = TICKS_PER_STEP if model == DEFAULT_MODEL else 1
        self.loop = ClosedLoop(n, "mellinger", gains, model, ticks_per_step=ticks)
        self.dt = self.loop.dt
        """Physics step, s."""
        self.inner = int(round(cfg.period_s / self.dt))
        """Physics steps per control period."""
        self.max_chunks = max(1, int(math.ceil(cfg.step_timeout_s / cfg.period_s - 1e-9)))
        self.target = np.asarray(cfg.target, dtype=float)
        self.hover_pwm = thrust_to_pwm(model.mass * GRAVITY / 4.0, model)
        self.time_s = np.zeros(n)
        """Episode time of each drone, s."""
        self.steps = np.zeros(n, dtype=np.int64)
        """Actions taken in the current episode of each drone."""
        self.start = np.zeros((n, 3))
        self.disturbance = cfg.disturbance
        """The force schedule; replaceable between episodes (robustness studies)."""
        self.wind_n: np.ndarray | None = None
        """A constant world-frame force (n, 3), N, on each drone on top of the schedule: a
        robustness sweep flies many step-disturbance magnitudes in one batch this way."""
        self._zeros3 = np.zeros((n, 3))
        self._sched_of: object = None
        self._sched: tuple = ()
        self.reset(np.ones(n, dtype=bool))

    @property
    def phys(self) -> Physics:
        """The batch's physics (state, external force)."""
        return self.loop.physics

    # --- episodes ----------------------------------------------------------------------
    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def draw_starts(self, k: int) -> np.ndarray:
        """``k`` start positions (k, 3), m, by the config's rule."""
        cfg = self.cfg
        starts = np.tile(np.asarray(cfg.start, dtype=float), (k, 1))
        if cfg.start_low is not None and cfg.start_high is not None:
            box = self.rng.uniform(cfg.start_low, cfg.start_high, size=(k, 3))
            use = self.rng.random(k) < cfg.random_start_prob
            starts[use] = box[use]
        return starts

    def reset(self, rows: np.ndarray, starts: np.ndarray | None = None) -> np.ndarray:
        """Start new episodes for the drones selected by ``rows`` (bool (n,)); return all
        observations.  ``starts`` (n, 3) overrides the config's start rule for those rows."""
        rows = np.asarray(rows, dtype=bool)
        k = int(rows.sum())
        if k:
            new = self.draw_starts(k) if starts is None else np.asarray(starts, float)[rows]
            self.start[rows] = new
            floor = self.model.collision_half_height
            fresh = DroneState.at_rest(self.n)
            fresh.pos[rows] = new
            on_floor = fresh.pos[:, 2] <= floor
            fresh.pos[on_floor, 2] = floor  # resting on the floor, motors off
            fresh.rpm[~on_floor] = self.model.hover_rpm  # in the air: hovering rotors
            self.loop.reset(rows, fresh)
            self.time_s[rows] = 0.0
            self.steps[rows] = 0
        return observe(self.phys.state())

    # --- execution ---------------------------------------------------------------------
    def _forces(self, t: np.ndarray) -> np.ndarray | None:
        """The external force (n, 3), N, at episode times ``t`` (None: unchanged)."""
        if not self.disturbance:
            if self.wind_n is not None:
                return self.wind_n
            if self.phys.external_force.any():
                return np.zeros((self.n, 3))
            return None
        f = np.zeros((self.n, 3)) if self.wind_n is None else np.array(self.wind_n, dtype=float)
        starts, ends, forces = self._schedule()
        on = (t[:, None] >= starts) & (t[:, None] < ends)
        # only the steps some drone is inside, in the schedule's order: the same sums, bit for
        # bit, as adding every step (a long schedule, v2's 61 steps, cost 1.2 ms per physics
        # step that way: most of an evaluation's time)
        for k in np.flatnonzero(on.any(axis=0)):
            f[on[:, k]] += forces[k]
        return f

    def _schedule(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The disturbance schedule as arrays: start s (S,), end s (S,), force N (S, 3)."""
        if self._sched_of is not self.disturbance:
            d = self.disturbance
            self._sched = (np.array([s.start_s for s in d], dtype=float),
                           np.array([s.start_s + s.duration_s for s in d], dtype=float),
                           [s.force_n for s in d])
            self._sched_of = d
        return self._sched

    def _fly_period(self, goal: np.ndarray, zoh: bool = False) -> None:
        """One control period with position setpoint ``goal`` (n, 3) for every drone."""
        sp = Setpoint(pos=goal, vel=self._zeros3, acc=self._zeros3)
        pwm = None
        for k in range(self.inner):
            force = self._forces(self.time_s + k * self.dt)
            if pwm is None or not zoh:
                pwm = self.loop.step(sp, force)
            else:
                self.loop.step(None, force, pwm=pwm)

    def _motors_period(self, pwm: np.ndarray) -> None:
        for k in range(self.inner):
            self.loop.step(None, self._forces(self.time_s + k * self.dt), pwm=pwm)

    def _fly_until_reached(self, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closed-loop execution; returns (arrived bool (n,), control periods used (n,))."""
        active = np.ones(self.n, dtype=bool)
        used = np.zeros(self.n, dtype=np.int64)
        saved: Snapshot | None = None
        tol2 = self.cfg.reach_tol_m ** 2
        for _ in range(self.max_chunks):
            self._fly_period(goal)
            used[active] += 1
            self.time_s[active] += self.cfg.period_s
            d2 = np.sum((self.phys.state().pos - goal) ** 2, axis=1)
            newly = active & (d2 < tol2)
            if newly.any():
                now = self.loop.snapshot()
                # the newly arrived rows as they are now, earlier arrivals as they were
                saved = now if saved is None else saved.where(newly, now)
                active &= ~newly
                if not active.any():
                    break
        if saved is not None:
            # drones that arrived before the last period wait where they arrived
            self.loop.restore(saved, ~active)
        return ~active, used

    def deltas(self, action: np.ndarray) -> np.ndarray:
        """Commanded displacements Δ (n, 3), m, for controller-based approaches."""
        if self.cfg.approach == "discrete":
            idx = np.asarray(action, dtype=np.int64).reshape(self.n)
            return np.asarray(PRIMITIVES, dtype=float)[idx] * self.cfg.action_scale
        a = np.clip(np.asarray(action, dtype=float).reshape(self.n, 3), -1.0, 1.0)
        return a * self.cfg.action_scale

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                dict[str, np.ndarray]]:
        """Advance every drone by one action.

        Returns observations (n, 12), rewards (n,), terminated (n,), truncated (n,) and
        per-drone info arrays: ``step_s`` (time the action took, s), ``arrived`` (the
        closed-loop step reached pos + Δ), ``distance_m`` (to the target after the step).
        """
        cfg = self.cfg
        p0 = np.array(self.phys.state().pos)
        arrived = np.zeros(self.n, dtype=bool)
        t0 = self.time_s.copy()
        if cfg.approach == "pure-rl":
            a = np.clip(np.asarray(action, dtype=float).reshape(self.n, 4), -1.0, 1.0)
            self._motors_period(self.hover_pwm * (1.0 + cfg.pwm_span * a))
            self.time_s += cfg.period_s
            aim = np.array(self.phys.state().pos)
        else:
            delta = climb_first(self.deltas(action), p0[:, 2], cfg.climb_below_m)
            aim = p0 + delta
            if cfg.approach == "open-loop":
                self._fly_period(aim, zoh=cfg.open_loop_zoh)
                self.time_s += cfg.period_s
            else:
                # a setpoint on (or below) the floor can never be reached: lift it
                goal = aim.copy()
                np.maximum(goal[:, 2], cfg.min_setpoint_z_m, out=goal[:, 2])
                arrived, _ = self._fly_until_reached(goal)
        reward = -np.sum((aim - self.target) ** 2, axis=1)
        s = self.phys.state()
        obs = observe(s)
        self.steps += 1
        dist = np.linalg.norm(s.pos - self.target, axis=1)
        rpy = obs[:, 3:6]
        bad = ~np.isfinite(obs).all(axis=1)
        terminated = bad | (dist > cfg.bound_m) | (np.abs(rpy[:, :2]) > cfg.max_tilt_rad).any(axis=1)
        if bad.any():
            obs[bad] = 0.0
            reward[bad] = 0.0
        reward = reward - cfg.crash_penalty * terminated
        truncated = (self.steps >= cfg.max_steps) & ~terminated
        info = {"step_s": self.time_s - t0, "arrived": arrived, "distance_m": dist}
        return obs, reward, terminated, truncated, info
