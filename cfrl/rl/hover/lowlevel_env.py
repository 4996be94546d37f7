"""N low-level hover episodes stepped together on the batched numpy physics.

Action (4 numbers in [−1, 1], held for one control period of ``1/control_hz`` s):

- ``pure-rl``: motor commands m1..m4, PWM = hover PWM · (1 + pwm_span · a);
- ``rates``: collective thrust PWM = hover PWM · (1 + thrust_span · a₀) and body rates
  a₁₋₃ · max_rate_dps (deg/s), executed at 500 Hz by the firmware PID's attitude-rate mode
  (:class:`cfrl.control.pid_rate_batch.BatchRateController`) and its power distribution.

Between the PWM and the physics sits the motor model: a first-order lag of a randomised time
constant and a randomised thrust-map gain (domain randomisation, with a randomised weight;
``randomise=False`` gives the nominal drone the evaluations fly).  On a population around a
calibrated model (``--model``) :class:`cfrl.rl.hover.lowlevel_population.PopulationLowLevelBatch`
replaces this randomisation by the members' airframes and identified effects.

Observation (actor, :meth:`LowLevelBatch.observe`): position error clipped to ``pos_clip_m``,
the body-to-world rotation matrix (row-major), velocity / vel_scale, body rate / rate_scale,
the last ``history`` actions (newest first).  The critic also gets the randomised parameters
and the lagged motor commands (:meth:`LowLevelBatch.privileged`).

Reward: :class:`cfrl.rl.hover.lowlevel_config.RewardWeights`.  The report's reward
−‖pos − target‖² is returned beside it (``info["report_reward"]``) for the summary tables.
"""

from __future__ import annotations

import math

import numpy as np

from cfrl.control.pid_rate_batch import BatchRateController
from cfrl.control.power import PWM_MAX, thrust_to_pwm
from cfrl.errors import ConfigError
from cfrl.geometry import RAD2DEG, rotation_matrices
from cfrl.model import CF2X, DEFAULT_MODEL, GRAVITY
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
from cfrl.sim.kernel import ClosedLoop

DT = 0.002
"""Physics step, s (500 Hz, as every other simulation path)."""
MANUAL_THRUST_MIN = 10001.0
MANUAL_THRUST_MAX = 60000.0
"""The thrust range cflib's ``send_setpoint_manual`` can express, PWM counts."""


def clip_norm(e: np.ndarray, limit: float) -> np.ndarray:
    """Vectors (n, 3) scaled down to at most ``limit`` long."""
    norm = np.linalg.norm(e, axis=1, keepdims=True)
    return e * np.minimum(1.0, limit / np.maximum(norm, 1e-12))


def actor_observation(cfg: LowLevelEnvConfig, pos: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                      omega: np.ndarray, history: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The actor's input (n, obs_dim) float32 from positions (n, 3) m, rotation matrices
    (n, 3, 3), velocities (n, 3) m/s, body rates (n, 3) rad/s and action history (n, H, 4).

    The one definition, used in training, evaluation and flight."""
    n = pos.shape[0]
    e = clip_norm(pos - target, cfg.pos_clip_m)
    return np.concatenate([e, rot.reshape(n, 9), vel / cfg.vel_scale, omega / cfg.rate_scale,
                           history.reshape(n, -1)], axis=1).astype(np.float32)


def _random_rotations(rng: np.random.Generator, k: int, max_angle: float) -> np.ndarray:
    """Quaternions (k, 4) x, y, z, w: a random axis turned by up to ``max_angle`` rad."""
    axis = rng.normal(size=(k, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.0, max_angle, size=(k, 1))
    return np.c_[axis * np.sin(angle / 2), np.cos(angle / 2)]


class LowLevelBatch:
    """``n`` independent low-level hover episodes on one batched physics."""

    def __init__(self, cfg: LowLevelEnvConfig, n: int = 1, seed: int | None = None,
                 model: CF2X = DEFAULT_MODEL, randomise: bool = True) -> None:
        if n < 1:
            raise ConfigError("a low-level batch needs at least one drone")
        self.cfg = cfg
        self.n = n
        self.model = model
        self.randomise = randomise
        self.rng = np.random.default_rng(seed)
        # the closed-loop kernel, its physics stepped with the PWM given (no Mellinger under
        # a low-level policy; for rates the PWM comes from the firmware's rate loop below)
        self.loop = ClosedLoop(n=n, model=model, ticks_per_step=2)
        self.phys = self.loop.physics
        self.inner = int(round(cfg.period_s / DT))
        self.target = np.asarray(cfg.target, dtype=float)
        self.hover_pwm = thrust_to_pwm(model.mass * GRAVITY / 4.0, model)
        self.rates = BatchRateController(n) if cfg.approach == "rates" else None
        self.curriculum = 1.0
        """Factor on the reward's regularising terms (the trainer raises it to 1)."""
        self.start_scale = 1.0
        """Box starts are drawn this far (a share of the box) from the target (the trainer
        raises it to 1); floor starts and the preset's start stay where they are."""
        self.wind_n: np.ndarray | None = None
        """A constant world-frame force (n, 3), N, on each drone (robustness sweeps)."""
        self.thrust_gain = np.ones(n)
        self.weight_n = np.zeros(n)
        self.alpha = np.ones(n)
        self.tau_s = np.zeros(n)
        self.motor_pwm = np.zeros((n, 4))
        """The lagged PWM the physics gets."""
        self.history = np.zeros((n, cfg.history, 4))
        self.steps = np.zeros(n, dtype=np.int64)
        self.time_s = np.zeros(n)
        self.start = np.zeros((n, 3))
        self.reset(np.ones(n, dtype=bool))

    # --- episodes ----------------------------------------------------------------------
    def draw_starts(self, k: int) -> np.ndarray:
        cfg = self.cfg
        starts = self.rng.uniform(cfg.start_low, cfg.start_high, size=(k, 3))
        # the start curriculum: box starts drawn closer to the target early in training
        starts = self.target + self.start_scale * (starts - self.target)
        floor = self.rng.random(k) < cfg.floor_prob
        starts[floor, 2] = 0.0
        exact = self.rng.random(k) < cfg.start_prob
        starts[exact] = cfg.start
        return starts

    def reset(self, rows: np.ndarray, starts: np.ndarray | None = None) -> None:
        """New episodes for ``rows`` (bool (n,)); ``starts`` (n, 3) overrides the draw (and
        then the drone starts level and still, as evaluations do)."""
        rows = np.asarray(rows, dtype=bool)
        k = int(rows.sum())
        if not k:
            return
        cfg, m, s = self.cfg, self.model, self.phys.state()
        drawn = starts is None
        new = self.draw_starts(k) if drawn else np.asarray(starts, dtype=float)[rows].copy()
        floor = new[:, 2] <= m.collision_half_height
        new[floor, 2] = m.collision_half_height
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (k, 1))
        vel = np.zeros((k, 3))
        omega = np.zeros((k, 3))
        air = ~floor
        if drawn and air.any():
            a = int(air.sum())
            quat[air] = _random_rotations(self.rng, a, cfg.init_tilt_rad)
            vel[air] = clip_norm(self.rng.normal(size=(a, 3)), 1.0) * self.rng.uniform(
                0, cfg.init_speed_mps, (a, 1))
            omega[air] = clip_norm(self.rng.normal(size=(a, 3)), 1.0) * self.rng.uniform(
                0, cfg.init_rate_rps, (a, 1))
        s.pos[rows] = new
        s.vel[rows] = vel
        s.quat[rows] = quat
        s.omega[rows] = omega
        rpm = np.where(floor[:, None], 0.0, m.hover_rpm)
        s.rpm[rows] = rpm
        if self.randomise:
            self.thrust_gain[rows] = 1.0 + self.rng.uniform(-cfg.thrust_frac, cfg.thrust_frac, k)
            self.weight_n[rows] = m.mass * GRAVITY * self.rng.uniform(-cfg.mass_frac, cfg.mass_frac, k)
            self.tau_s[rows] = self.rng.uniform(0.0, cfg.motor_tau_max_s, k)
        else:
            self.thrust_gain[rows], self.weight_n[rows], self.tau_s[rows] = 1.0, 0.0, 0.0
        self.alpha[rows] = np.minimum(1.0, DT / np.maximum(self.tau_s[rows], 1e-9))
        hover = self.hover_col()
        self.motor_pwm[rows] = np.where(floor[:, None], 0.0, hover[rows] if np.ndim(hover) else hover)
        self.history[rows] = 0.0
        self.steps[rows] = 0
        self.time_s[rows] = 0.0
        self.start[rows] = new
        if self.rates is not None:
            self.rates.reset(rows, s.quat)

    def hover_col(self) -> float | np.ndarray:
        """The command the actions are centred on: ``hover_pwm`` (one for all), or per drone
        as a column (n, 1) where ``hover_pwm`` holds one per drone (n,)."""
        h = self.hover_pwm
        return h[:, None] if isinstance(h, np.ndarray) else h

    # --- observation -------------------------------------------------------------------
    def observe(self) -> np.ndarray:
        s = self.phys.state()
        return actor_observation(self.cfg, s.pos, rotation_matrices(s.quat), s.vel, s.omega,
                                 self.history, self.target)

    def privileged(self) -> np.ndarray:
        """Critic-only input (n, 7): randomised parameters, lagged motor commands."""
        cfg = self.cfg
        dr = np.c_[(self.thrust_gain - 1.0) / max(cfg.thrust_frac, 1e-9),
                   self.weight_n / max(cfg.mass_frac * self.model.mass * GRAVITY, 1e-9),
                   self.tau_s / max(cfg.motor_tau_max_s, 1e-9)]
        return np.concatenate([dr, self.motor_pwm / self.hover_col() - 1.0], axis=1).astype(np.float32)

    # --- execution ---------------------------------------------------------------------
    def commands(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """rates: (thrust PWM (n,), body rates deg/s (n, 3)) of actions in [−1, 1]."""
        cfg = self.cfg
        hover = self.hover_col()
        a0 = a[:, 0]
        span = cfg.thrust_span if cfg.thrust_headroom is None else np.where(a0 > 0.0, cfg.up_span(),
                                                                            cfg.thrust_span)
        thrust = np.clip((hover[:, 0] if np.ndim(hover) else hover) * (1.0 + span * a0),
                         MANUAL_THRUST_MIN, MANUAL_THRUST_MAX)
        return thrust, a[:, 1:4] * np.asarray(cfg.max_rate_dps)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                 dict[str, np.ndarray]]:
        """Advance every drone one control period; returns observations (n, obs_dim),
        rewards (n,), terminated (n,), truncated (n,) and info arrays ``report_reward``,
        ``distance_m``."""
        cfg, w = self.cfg, self.cfg.reward
        a = np.clip(np.asarray(action, dtype=float).reshape(self.n, 4), -1.0, 1.0)
        s = self.phys.state()
        force = np.zeros((self.n, 3)) if self.wind_n is None else np.array(self.wind_n, dtype=float)
        force[:, 2] -= self.weight_n
        gain = self.thrust_gain[:, None]
        alpha = self.alpha[:, None]
        # thrust-map gain on the PWM (an affine PWM→RPM map: the same as scaling its slope),
        # then the motor's first-order lag
        if self.rates is None:
            u = np.clip(self.hover_col() * (1.0 + cfg.pwm_span * a) * gain, 0.0, PWM_MAX)
        else:
            thrust, rates = self.commands(a)
        for _ in range(self.inner):
            if self.rates is not None:
                cmd = self.rates.step_500hz(thrust, rates, s.quat, s.omega * RAD2DEG)
                u = np.clip(cmd * gain, 0.0, PWM_MAX)
            self.motor_pwm += alpha * (u - self.motor_pwm)
            self.loop.step(None, force, pwm=self.motor_pwm)
            s = self.phys.state()
        prev = self.history[:, 0].copy()
        self.history = np.roll(self.history, 1, axis=1)
        self.history[:, 0] = a
        self.steps += 1
        self.time_s += cfg.period_s
        rot = rotation_matrices(s.quat)
        obs = actor_observation(cfg, s.pos, rot, s.vel, s.omega, self.history, self.target)
        e = s.pos - self.target
        dist = np.linalg.norm(e, axis=1)
        r33 = rot[:, 2, 2]
        c = self.curriculum
        cost = (w.pos * np.minimum(dist, cfg.pos_clip_m) + w.att * (1.0 - r33)
                + c * (w.vel * np.sum(s.vel ** 2, axis=1) + w.rate * np.sum(s.omega ** 2, axis=1)
                       + w.act * np.sum(a ** 2, axis=1) + w.dact * np.sum((a - prev) ** 2, axis=1)))
        reward = w.alive - cost
        bad = ~np.isfinite(obs).all(axis=1)
        terminated = bad | (dist > cfg.bound_m) | (r33 < math.cos(cfg.max_tilt_rad))
        if bad.any():
            obs[bad] = 0.0
            reward[bad] = 0.0
        reward = reward - w.crash * terminated
        truncated = (self.steps >= cfg.max_steps) & ~terminated
        info = {"report_reward": -dist ** 2, "distance_m": dist}
        return obs, reward.astype(np.float32), terminated, truncated, info
