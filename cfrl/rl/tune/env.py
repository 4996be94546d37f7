"""The gain-tuning env of the report: TD3 picks the Mellinger's twelve gains, a circle judges.

Design — how an episode maps onto flight time
---------------------------------------------
An episode is **one step** and that step is **one whole training flight**: the action is a
complete gain set, the drone flies the training circle with it for ``flight_s`` seconds, and
the reward is the mean over the flight's physics steps (2 ms, or 1 ms, see
``TuneEnvConfig.ticks_per_step``) of −(s′ − t)², s′ the position
after the tick and t the next point of the target circle.  Why not one env step per control
tick (or per segment) with gains changed mid-flight?

* The product of tuning is *one* gain set for the whole flight, and the tracking error a gain
  set causes shows only over seconds (the z integrator absorbs the sim's 0.027 kg drone against
  the firmware's 0.029 kg assumption with a time constant of kp_z/ki_z ≈ 25 s).  With gains
  changing every segment the reward of a segment mostly reflects earlier segments' gains and
  TD3 would have to learn that credit assignment from 1000 samples; a one-step episode gives
  the critic the flight's cost of exactly the gains that caused it, so TD3 becomes a learned
  surrogate (critic) plus gradient ascent on it (actor), which improves on the defaults
  within the report's 1000 timesteps.
* The observation is the drone's position and orientation at the start of the flight, drawn
  around the circle's first point (±``start_jitter_m``, roll/pitch ±``start_tilt_rad``), so a
  gain set is also judged on recovering from a start offset and the actor is a function of
  the state, as the report describes.  The tuned set is the actor's action at the nominal
  start (on the circle, level).
* One flight takes ``flight_s`` of simulated time (2500 steps of 2 ms); :class:`GainTuneVecEnv` flies
  ``n`` of them in one numpy batch, so the 1000 flights of the report config take 26–28 s of
  training on 2 cores at load average ~3 (measured; 56 s at load 4–5).

Action: ``Box(-1, 1, (12,))``, one entry per gain of ``REPORT_GAIN_NAMES`` (the report's table
order), see :class:`GainMap`.  Observation: ``Box((6,))`` = x, y, z (m), roll, pitch, yaw (rad).
Reward: −mean(min(|s′ − t|², cap²)) / scale², i.e. in cm² by default; the cap bounds the cost of
a flight that diverges so one bad sample cannot swamp the critic.  Every episode terminates
after its one step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from cfrl.control.gains import NAMED_SETS, REPORT_GAIN_NAMES, MellingerGains, validate
from cfrl.control.setpoint import Setpoint
from cfrl.control.trajectories import Circle
from cfrl.geometry import quat_from_rpy, rpy_from_quat
from cfrl.rl.common.vec_env import BatchedVecEnv
from cfrl.rl.tune.config import TuneEnvConfig
from cfrl.sim.kernel import TICK_S, ClosedLoop
from cfrl.sim.state import hover_state
from cfrl.sim.track import can_track, track

N_ACTIONS = len(REPORT_GAIN_NAMES)

# Derivative gain -> the proportional gain of the same loop (damping ratio ∝ kd / √kp).
DAMPING_PAIRS: dict[str, str] = {"kd_xy": "kp_xy", "kd_z": "kp_z", "kw_xy": "kR_xy", "kw_z": "kR_z"}
INTEGRAL_GAINS: tuple[str, ...] = ("ki_xy", "ki_z", "ki_m_xy", "ki_m_z")
# Derivative gains whose action may add damping.  Not kd_z: the default z loop is already
# overdamped (ζ ≈ 1.05 firmware, 1.3 report-default, on the 0.029 kg the firmware assumes),
# so more damping only slows a climb and lets ki_z wind up meanwhile (measured: 0.29 %
# overshoot on the 0.5 m step against the default's 0.25 %).
MAY_ADD_DAMPING: tuple[str, ...] = ("kd_xy", "kw_xy", "kw_z")
# Observation bounds: a generous box around any flight the tests fly (x, y, z m; rpy rad).
OBS_LOW = np.array([-5.0, -5.0, 0.0, -np.pi, -np.pi / 2, -np.pi], dtype=np.float32)
OBS_HIGH = np.array([5.0, 5.0, 5.0, np.pi, np.pi / 2, np.pi], dtype=np.float32)
DIVERGED_M = 1.0
"""A flight whose error ever exceeds this (or turns non-finite) is reported as diverged, m."""


def observation_space() -> gym.spaces.Box:
    return gym.spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)


def action_space() -> gym.spaces.Box:
    return gym.spaces.Box(-1.0, 1.0, shape=(N_ACTIONS,), dtype=np.float32)


def trimmed_defaults(cfg: TuneEnvConfig) -> MellingerGains:
    """The set the actions are relative to: the named ``cfg.defaults``, with ``cfg.model``'s
    feed-forward when ``cfg.trim`` (:mod:`cfrl.sim.trim`)."""
    base = NAMED_SETS[cfg.defaults]
    if not cfg.trim:
        return base
    from cfrl.sim.models import load_named
    from cfrl.sim.trim import feed_forward

    return feed_forward(load_named(cfg.model)).apply(base)


class GainMap:
    """Actions in [-1, 1]¹² ↔ Mellinger gain sets, relative to a named default set.

    Each gain g with default d is d · ρ^a (ρ = ``gain_range``): a = 0 is the default set, the
    scale is logarithmic so halving and doubling are equally easy to reach, and every value
    stays inside ``gains.BOUNDS``.

    With ``conservative`` (the default) two classes of gains may only move the safe way:

    * a derivative gain (kd_xy, kd_z, kw_xy, kw_z) is d · √f_p · ρ_ζ^max(a, 0), f_p the factor
      of its loop's proportional gain and ρ_ζ = ``damping_range``: a faster loop keeps the
      default's damping ratio (ζ ∝ kd/√kp) and the agent may only add damping;
    * an integral gain (ki_xy, ki_z, ki_m_xy, ki_m_z) is d · ρ^min(a, 0): never more integral
      action than the default (so ki_m_xy, 0 by default, stays 0).

    Why: the reward (squared tracking error on a circle) rewards stiffness and integral action
    and barely sees damping, but a 0.5 m step does: measured over the box with ρ = 3, the
    best-rewarded sets of an unconstrained search overshoot that step by 30 % (too little
    damping) or by 1–6 % (integral wind-up while rising), which is not what an operator wants
    pushed to a drone.  Without ``conservative`` every gain is two-sided and a zero-default
    gain is max(a, 0) · ``zero_default_span``.  Gains outside the report's twelve keep the
    default set's values.
    """

    def __init__(self, cfg: TuneEnvConfig) -> None:
        self.defaults: MellingerGains = trimmed_defaults(cfg)
        self.defaults_name = cfg.defaults
        self.rho = cfg.gain_range
        self.span = cfg.zero_default_span
        self.conservative = cfg.conservative
        self.damping_range = cfg.damping_range
        self._d = np.array([getattr(self.defaults, n) for n in REPORT_GAIN_NAMES], dtype=float)
        self._idx = {n: i for i, n in enumerate(REPORT_GAIN_NAMES)}

    def values(self, actions: np.ndarray) -> np.ndarray:
        """Gain values (N, 12) for actions (N, 12) (clipped to [-1, 1] first)."""
        a = np.clip(np.asarray(actions, dtype=float).reshape(-1, N_ACTIONS), -1.0, 1.0)
        factor = self.rho ** a
        if self.conservative:
            for kd, kp in DAMPING_PAIRS.items():
                i, j = self._idx[kd], self._idx[kp]
                extra = np.maximum(a[:, i], 0.0) if kd in MAY_ADD_DAMPING else 0.0
                factor[:, i] = np.sqrt(factor[:, j]) * self.damping_range ** extra
            for ki in INTEGRAL_GAINS:
                i = self._idx[ki]
                factor[:, i] = self.rho ** np.minimum(a[:, i], 0.0)
        vals = self._d * factor
        if not self.conservative:
            zero = self._d == 0.0
            vals[:, zero] = np.maximum(a[:, zero], 0.0) * self.span
        return vals

    def gains(self, action: np.ndarray) -> MellingerGains:
        """The validated gain set of one action."""
        return self.gains_batch(np.asarray(action)[None, :])[0]

    def gains_batch(self, actions: np.ndarray) -> list[MellingerGains]:
        vals = self.values(actions)
        return [validate(dataclasses.replace(
            self.defaults, **{n: float(v) for n, v in zip(REPORT_GAIN_NAMES, row, strict=True)}))
            for row in vals]


@dataclass
class FlightResult:
    """Outcome of a batch of training flights, one entry per drone."""

    reward: np.ndarray
    """(N,) the episode reward (see the module docstring)."""
    rmse_m: np.ndarray
    """(N,) RMS of the unclipped 3D position error against the next target point, m."""
    diverged: np.ndarray
    """(N,) bool: the error exceeded ``DIVERGED_M`` or the state turned non-finite."""
    final_obs: np.ndarray
    """(N, 6) observation at the end of the flight (clipped to the observation space)."""


class TuningFlights:
    """The training task: fly N gain sets on the circle from N start states, in one batch."""

    def __init__(self, cfg: TuneEnvConfig, seed: int | None = None) -> None:
        self.cfg = cfg
        self.gain_map = GainMap(cfg)
        self._named = None
        if cfg.model != "cf2x" or cfg.randomize:
            from cfrl.sim.models import load_named

            self._named = load_named(cfg.model)
        self._pop_rng = np.random.default_rng(None if seed is None else seed + 7919)
        self.circle = Circle(radius=cfg.radius, duration=cfg.period, z0=cfg.altitude)
        self.ticks_per_step = cfg.physics_ticks
        self.compiled = True
        """Fly each batch in one compiled call where the kernel allows (:mod:`cfrl.sim.track`;
        the same flights as the step-by-step loop, which False forces)."""
        self.dt = self.ticks_per_step * TICK_S
        """Physics step of a training flight, s (see ``TuneEnvConfig.ticks_per_step``)."""
        self.steps = int(round(cfg.flight_s / self.dt))
        ticks = np.arange(self.steps + 1) * self.dt
        # Past one period the circle would hold its end point; wrapping keeps it circling.
        p, v, a = self.circle.sample(np.mod(ticks, cfg.period))
        self._ref = p, v, a
        self.start_point = p[0].copy()

    @staticmethod
    def _default_model() -> Any:
        from cfrl.model import DEFAULT_MODEL

        return DEFAULT_MODEL

    def nominal_obs(self) -> np.ndarray:
        """The observation at the nominal start: on the circle's first point, level."""
        return np.concatenate([self.start_point, np.zeros(3)]).astype(np.float32)

    def sample_starts(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """N start observations around the nominal one (uniform jitter and tilt)."""
        obs = np.tile(self.nominal_obs().astype(float), (n, 1))
        obs[:, :3] += rng.uniform(-self.cfg.start_jitter_m, self.cfg.start_jitter_m, (n, 3))
        obs[:, 3:5] += rng.uniform(-self.cfg.start_tilt_rad, self.cfg.start_tilt_rad, (n, 2))
        return obs.astype(np.float32)

    def fly(self, actions: np.ndarray, starts: np.ndarray) -> FlightResult:
        """Fly one flight per row of ``actions`` (N, 12) from ``starts`` (N, 6)."""
        actions = np.asarray(actions, dtype=float).reshape(-1, N_ACTIONS)
        starts = np.asarray(starts, dtype=float).reshape(-1, 6)
        n = len(actions)
        if len(starts) != n:
            raise ValueError("one start per action")
        sets = self.gain_map.gains_batch(actions)
        pop = None
        if self._named is not None:
            from cfrl.sim.population import sample

            # a fresh population draw per batch of flights (member 0, the model, only if nominal)
            pop = sample(self._named.model, self._named.effects, n + 1,
                         int(self._pop_rng.integers(2**31)), randomize=self.cfg.randomize)
            pop = pop.take(np.arange(1, n + 1))
        loop = ClosedLoop(n, "mellinger", sets, pop.models if pop else self._default_model(),
                          ticks_per_step=self.ticks_per_step)
        state = hover_state(np.zeros(3), n=n)
        state.pos[:] = starts[:, :3]
        state.quat[:] = quat_from_rpy(starts[:, 3:])
        loop.set_state(state)
        ref_p, ref_v, ref_a = self._ref
        cap2 = self.cfg.error_cap_m ** 2
        clipped = np.zeros(n)
        raw = np.zeros(n)
        worst = np.zeros(n)
        # A diverging drone overflows harmlessly; its error is counted at the cap.
        fx = None
        if pop is not None and any(e.any for e in pop.effects):
            from cfrl.sim.effects_loop import EffectsStep

            fx = EffectsStep(loop, pop.models, pop.effects)
        pos_error = None if pop is None else pop.estimate_error(self.steps, self.dt)
        with np.errstate(all="ignore"):
            if fx is None and pos_error is None and self.compiled and can_track(loop):
                # the same flight in one compiled call (cfrl.sim.track), then the same error
                # sums over its positions, elementwise and added in step order
                err = track(loop, ref_p[:-1], ref_v[:-1], ref_a[:-1]) - ref_p[1:, None, :]
                e2 = np.einsum("kij,kij->ki", err, err)
                finite = np.isfinite(e2)
                e2 = np.where(finite, e2, np.inf)
                clipped += np.add.reduce(np.minimum(e2, cap2), axis=0)
                raw += np.add.reduce(np.where(finite, e2, 0.0), axis=0)
                worst = np.maximum(worst, np.maximum.reduce(e2, axis=0))
            else:
                for k in range(self.steps):
                    pwm = loop.command(Setpoint(pos=ref_p[k], vel=ref_v[k], acc=ref_a[k]),
                                       None if pos_error is None else pos_error[k])
                    if fx is None:
                        loop.step(None, pwm=np.nan_to_num(pwm))
                    else:
                        fx.step(pwm, t_s=k * self.dt)
                    err = loop.state().pos - ref_p[k + 1]
                    e2 = np.einsum("ij,ij->i", err, err)
                    finite = np.isfinite(e2)
                    e2 = np.where(finite, e2, np.inf)
                    clipped += np.minimum(e2, cap2)
                    raw += np.where(finite, e2, 0.0)
                    worst = np.maximum(worst, e2)
            s = loop.state()
            final = np.concatenate([s.pos, rpy_from_quat(s.quat)], axis=1)
        final = np.clip(np.nan_to_num(final), OBS_LOW, OBS_HIGH).astype(np.float32)
        reward = -(clipped / self.steps) / self.cfg.error_scale_m ** 2
        return FlightResult(reward=reward, rmse_m=np.sqrt(raw / self.steps),
                            diverged=worst > DIVERGED_M ** 2, final_obs=final)


class GainTuneEnv(gym.Env):
    """One training flight per episode (see the module docstring for the design)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, cfg: TuneEnvConfig | None = None) -> None:
        super().__init__()
        self.config = cfg or TuneEnvConfig()
        self.flights = TuningFlights(self.config)
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._start: np.ndarray | None = None

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._start = self.flights.sample_starts(self.np_random, 1)[0]
        return self._start.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._start is None:
            raise RuntimeError("call reset() before step()")
        res = self.flights.fly(np.asarray(action)[None, :], self._start[None, :])
        self._start = None
        info = {"rmse_m": float(res.rmse_m[0]), "diverged": bool(res.diverged[0])}
        return res.final_obs[0], float(res.reward[0]), True, False, info


class GainTuneVecEnv(BatchedVecEnv):
    """``n`` :class:`GainTuneEnv` flights per step, simulated together in one numpy batch.

    Every step ends every episode, so each step also resets all ``n`` envs in place, as SB3's
    ``DummyVecEnv`` does (the finished observation in ``terminal_observation``).
    ``history`` keeps each step's rewards for the learning curve.
    """

    def __init__(self, cfg: TuneEnvConfig, n: int, seed: int | None = None) -> None:
        self.config = cfg
        self.flights = TuningFlights(cfg, seed)
        self._rng = np.random.default_rng(seed)
        super().__init__(n, observation_space(), action_space())
        self._obs = self.flights.sample_starts(self._rng, n)
        self._actions = np.zeros((n, N_ACTIONS))
        self.history: list[np.ndarray] = []

    def reset(self) -> np.ndarray:
        if self._seeds[0] is not None:
            self._rng = np.random.default_rng(self._seeds[0])
        self._reset_seeds()
        self._obs = self.flights.sample_starts(self._rng, self.num_envs)
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        res = self.flights.fly(self._actions, self._obs)
        self.history.append(res.reward.copy())
        infos = [{"terminal_observation": res.final_obs[i], "TimeLimit.truncated": False,
                  "rmse_m": float(res.rmse_m[i]), "diverged": bool(res.diverged[i])}
                 for i in range(self.num_envs)]
        self._obs = self.flights.sample_starts(self._rng, self.num_envs)
        dones = np.ones(self.num_envs, dtype=bool)
        return self._obs.copy(), res.reward.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        return self._seeds
