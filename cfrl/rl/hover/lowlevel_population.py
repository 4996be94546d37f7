"""Low-level hover episodes on a population around a calibrated model.

:class:`PopulationLowLevelBatch` is :class:`~cfrl.rl.hover.lowlevel_env.LowLevelBatch` with
drone i flying member i of a :class:`~cfrl.sim.population.Population`: the member's airframe
(mass, thrust map, motor lag) in the physics and its identified effects (battery sag, the
firmware's battery-voltage compensation, motor trim, drag; :mod:`cfrl.sim.effects`) between
the policy's commands and the rotors, stepped by
:class:`~cfrl.sim.effects_batch.EffectsLoop` as the closed-loop population flights
do.  The env's own domain randomisation (its thrust gain, extra weight and motor lag) is off:
the population is the randomisation.  With ``redraw`` every new episode of a drone flies a
fresh member (``cfrl train hover --approach rates|pure-rl --config fast --model NAME
--randomize``); without, every episode flies the given members (the nominal model when
training without ``--randomize``; the population an evaluation judges).

Where the firmware's compensation acts (crazyflie-firmware ``stabilizer.c`` and
``motors.c``): the stabilizer runs the controller, the power distribution, then
``motorsCompensateBatteryVoltage`` and ``powerDistributionCap``, and hands the result to
``motorsSetRatio``; there, with ``motorPowerSet.enable`` = 1, the ratio is *replaced* by the
``motorPowerSet.m1..m4`` parameters.  So

- ``rates`` (thrust and body rates as a manual setpoint, the PID's rate loop and power
  distribution): compensated, as any controller's output.  The rotor map then sees at most
  ``65535 · volts(60 g) / v_ref`` = 3.034 / 4.2 = 72 % of full PWM whatever the battery, and
  cflib's manual setpoint carries at most 60000 (70.3 %) (the quadratic curve; a model with
  the 2025.12 cubic one has its own ceiling, found the same way through the
  :class:`~cfrl.sim.effects.Actuator`).  The rate loop's power distribution caps the motors
  at 65535 before the compensation (the firmware caps after it): the two differ only while a
  motor is asked for more than full command;
- ``pure-rl`` (four motor commands through ``motorPowerSet``): *not* compensated (the
  override comes after it): the rotors see the command times the loaded battery voltage over
  ``v_ref``, so a full battery gives more headroom and a sagging one less.

The policy's action stays around one hover command for every member (a policy does not know
which member it flies): :func:`hover_command`, the steady command that hovers the nominal
model through its effects (the command space a real flight streams), recorded as the
policy's ``hover_pwm``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.power import PWM_MAX
from cfrl.errors import ConfigError
from cfrl.model import CF2X
from cfrl.rl.hover.eval import EpisodeResult, fly_episodes
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
from cfrl.rl.hover.lowlevel_env import MANUAL_THRUST_MAX, LowLevelBatch
from cfrl.rl.hover.td3_torch import EvalRollout, Simulation
from cfrl.sim.effects import Effects
from cfrl.sim.effects_batch import EffectsLoop
from cfrl.sim.models import NamedModel
from cfrl.sim.population import Population, Spread, redraw_members, sample
from cfrl.sim.trim import hover_command as trim_hover_command
from cfrl.sim.trim import hover_commands as trim_hover_commands
from cfrl.sim.trim import hover_need, steady_seen_pwm

Redraw = Callable[[int], Population]
"""``k`` fresh members for the episodes about to start."""


def flown_effects(approach: str, effects: Effects) -> Effects:
    """The effects between a low-level policy's commands and the rotors: pure-rl's motor
    commands bypass the firmware's compensation (see the module notes)."""
    if approach == "pure-rl" and effects.compensation:
        return dataclasses.replace(effects, compensation=False)
    return effects


def command_ceiling(approach: str) -> float:
    """The largest command the approach can stream, PWM counts (rates: cflib's manual
    setpoint's 60000; pure-rl: the motor parameter's 65535)."""
    return MANUAL_THRUST_MAX if approach == "rates" else PWM_MAX


def hover_command(approach: str, model: CF2X, effects: Effects) -> float:
    """The steady command (PWM counts, the same on every motor) with which ``model`` hovers
    through :func:`flown_effects` (:func:`cfrl.sim.trim.hover_command` up to the approach's
    ceiling); ``inf`` where even the approach's ceiling is too weak."""
    return trim_hover_command(model, flown_effects(approach, effects), command_ceiling(approach))


def approach_headroom(approach: str, models: list[CF2X], effects: list[Effects], t_s: float = 0.0
                   ) -> np.ndarray:
    """Per member, ``t_s`` s into a flight: how far above what hover needs the approach can
    drive the rotors, a fraction; negative for a member no policy of this approach can hold
    in the air.  Each rotor must carry a quarter of the weight.  Every motor can be driven to
    65535 (pure-rl directly; rates through the rate loop's power distribution): the weakest
    motor (its trim) bounds it.  rates' collective thrust is also capped at cflib's 60000,
    and the power distribution's differential sums to zero over the motors, so the motors'
    mean is bounded by what 60000 gives (the compensation is close to linear over the few %
    involved)."""
    out = []
    for m, e in zip(models, effects, strict=True):
        eff = flown_effects(approach, e)
        need = hover_need(m)
        room = float(steady_seen_pwm(np.array([PWM_MAX]), m, eff, t_s)[0].min()) / need
        if approach == "rates":
            room = min(room, float(steady_seen_pwm(np.array([MANUAL_THRUST_MAX]), m, eff, t_s)[0].mean())
                       / need)
        out.append(room - 1.0)
    return np.array(out)


class PopulationLowLevelBatch(LowLevelBatch):
    """:class:`LowLevelBatch` (its own randomisation off) on members of ``pop`` (see the
    module notes).  ``hover_pwm`` is the command the actions are centred on (default: the
    nominal model's plain hover PWM, the env's own); ``nominal`` the model the critic's
    privileged parameters are relative to (default member 0); ``spread`` scales them."""

    def __init__(self, cfg: LowLevelEnvConfig, pop: Population, seed: int | None = 0,
                 redraw: Redraw | None = None, hover_pwm: float | None = None,
                 nominal: CF2X | None = None, spread: Spread = Spread(),
                 member_hover: bool = False) -> None:
        self._ready = False
        self._member_hover: np.ndarray | None = None
        self._redraw = redraw
        self.nominal = nominal or pop.models[0]
        self.spread = spread
        super().__init__(cfg, n=len(pop), seed=seed, model=pop.models[0], randomise=False)
        self.pop = Population(list(pop.models), [flown_effects(cfg.approach, e) for e in pop.effects],
                              pop.seed, pop.spread)
        self.loop = EffectsLoop(self.n, FIRMWARE_DEFAULTS, self.pop.models, self.pop.effects, 2)
        self.phys = self.loop.physics
        if hover_pwm is not None:
            self.hover_pwm = float(hover_pwm)
        if member_hover:
            self._member_hover = self._hover_commands(self.pop)
        self._ready = True
        self.reset(np.ones(self.n, dtype=bool))

    def reset(self, rows: np.ndarray, starts: np.ndarray | None = None) -> None:
        if not self._ready:
            super().reset(rows, starts)
            return
        rows = np.asarray(rows, dtype=bool)
        k = int(rows.sum())
        if not k:
            return
        loop: EffectsLoop = self.loop  # type: ignore[assignment]
        if self._redraw is not None:
            fresh = self._redraw(k)
            loop.set_members(rows, fresh.models, [flown_effects(self.cfg.approach, e) for e in fresh.effects])
            self.phys = loop.physics
            self.pop = Population(loop.models, loop.effects, self.pop.seed, self.pop.spread)
            if self._member_hover is not None:
                self._member_hover[rows] = self._hover_commands(fresh)
        super().reset(rows, starts)
        loop.reset(rows, self.phys.state().copy())
        s = self.phys.state()
        # in the air each member's rotors start at its own hover speed (the base: the nominal's)
        air = rows & (s.rpm[:, 0] > 0.0)
        s.rpm[air] = np.array([m.hover_rpm for m in self.pop.models])[air, None]
        # the effects' memory as a drone that has been on for a while: on the floor the
        # firmware's filtered voltage has settled on the battery at rest; in the air the drone
        # is already flying on the hover command, the filter settled on the loaded battery
        # (power-on's 4.2 V would under-drive the first 0.1 s of every episode: with the
        # rates approach's 1 % headroom above hover on the calibrated model, a loss of 10 cm
        # it cannot make up)
        v_rest = np.array([e.v_rest for e in self.pop.effects])
        r_load = np.array([e.r_load for e in self.pop.effects])
        loop.u_last[air] = self.motor_pwm[air]
        load = loop.u_last.mean(axis=1) / 65536.0
        loop.act.v_filtered[rows] = (v_rest - r_load * np.clip(load, 0.0, None))[rows]

    def _hover_commands(self, pop: Population) -> np.ndarray:
        """Each member's own hover command through the approach's effects (a member the
        approach cannot hold in the air: its ceiling), PWM counts."""
        top = command_ceiling(self.cfg.approach)
        h = trim_hover_commands(pop.models, [flown_effects(self.cfg.approach, e) for e in pop.effects], top)
        return np.minimum(h, top)

    def hover_col(self) -> float | np.ndarray:
        """With ``member_hover`` each member's own hover command (n, 1): what a policy centred
        on the hover it measures after take-off flies on that drone
        (:func:`cfrl.flight.lowlevel_loop.measure_hover_command`); else ``hover_pwm``."""
        if self._member_hover is None:
            return self.hover_pwm
        return self._member_hover[:, None]

    def privileged(self) -> np.ndarray:
        """Critic-only input (n, 7): each member's thrust map and mass relative to the nominal
        model (over their spreads), its motor lag (over the spread's maximum) and the motor
        commands relative to the hover command."""
        sp, nom = self.spread, self.nominal
        scale = np.array([m.pwm2rpm_scale for m in self.pop.models]) / nom.pwm2rpm_scale - 1.0
        mass = np.array([m.mass for m in self.pop.models]) / nom.mass - 1.0
        tau = np.array([m.motor_tau for m in self.pop.models])
        dr = np.c_[scale / max(sp.thrust_map, 1e-9), mass / max(sp.mass, 1e-9),
                   tau / max(sp.motor_tau_max, 1e-9)]
        return np.concatenate([dr, self.motor_pwm / self.hover_col() - 1.0], axis=1).astype(np.float32)


def lowlevel_population_rollout(actor: Callable[[np.ndarray], np.ndarray], env: LowLevelEnvConfig,
                                pop: Population, starts: np.ndarray, steps: int, arrive_m: float = 0.05,
                                hover_pwm: float | None = None, settle_steps: int = 0,
                                wind_n: np.ndarray | None = None,
                                member_hover: bool = False) -> list[EpisodeResult]:
    """Every member of ``pop`` flies one episode of ``steps`` actions from each start (S, 3)
    in one batch, results start-major (start s, member i at s · len(pop) + i); as
    :func:`cfrl.rl.hover.lowlevel_eval.rollout`: level and still starts, no noise, the
    report's reward.  ``hover_pwm``: the policy's (its manifest's), else the nominal model's
    plain hover PWM (``member_hover``: each member's own, as a policy centred on its measured
    hover flies); ``wind_n`` a constant force (3,) or (len(pop) · S, 3), N, on each drone."""
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    if not len(pop):
        raise ConfigError("a population needs at least one member")
    m = len(pop)
    big = Population(pop.models * len(starts), pop.effects * len(starts), pop.seed, pop.spread)
    per = np.repeat(starts, m, axis=0)
    batch = PopulationLowLevelBatch(env.replace(max_steps=steps), big, hover_pwm=hover_pwm,
                                    member_hover=member_hover)
    if wind_n is not None:
        batch.wind_n = np.array(np.broadcast_to(np.asarray(wind_n, dtype=float), (len(big), 3)))
    batch.reset(np.ones(len(big), dtype=bool), per)
    return fly_episodes(batch, batch.observe(), per, batch.target, actor, steps, arrive_m, settle_steps,
                        reward_of=lambda _, info: info["report_reward"])


def model_hover_pwm(approach: str, named: NamedModel) -> float:
    """The command the actions of a policy trained on ``named`` are centred on: the steady
    command that hovers the model through its effects
    (:func:`~cfrl.rl.hover.lowlevel_population.hover_command`); ConfigError where the
    approach cannot hold it in the air at all."""
    h = hover_command(approach, named.model, named.effects)
    if not np.isfinite(h):
        raise ConfigError(f"{named.name} cannot hover under {approach}: its rotors need more than the "
                          f"{command_ceiling(approach):.0f} PWM counts {approach} can command gives "
                          "through the model's effects")
    return h


def lowlevel_nominal_rollout(named: NamedModel, hover_pwm: float) -> EvalRollout:
    """:func:`cfrl.rl.hover.lowlevel_eval.rollout` on the model itself with its effects, the
    actions centred on ``hover_pwm`` (a policy trained with ``--model``: its evaluations)."""
    nominal = sample(named.model, named.effects, 1, 0, Spread(), False)

    def fly(actor: Any, env: LowLevelEnvConfig, starts: np.ndarray, steps: int, arrive_m: float = 0.05,
            settle_steps: int = 0, wind_n: np.ndarray | None = None) -> list[EpisodeResult]:
        return lowlevel_population_rollout(actor, env, nominal, starts, steps, arrive_m, hover_pwm,
                                           settle_steps, wind_n=wind_n)

    return fly


def population_simulation(env: LowLevelEnvConfig, named: NamedModel, randomize: bool, seed: int,
                          hover_pwm: float) -> Simulation:
    """Training on ``named``: every episode a fresh member of the population around it
    (``randomize``) or the model itself, the env's own randomisation off; the periodic
    evaluations fly the model itself."""
    draw = redraw_members(named, randomize, seed)

    def batch(n: int, batch_seed: int) -> PopulationLowLevelBatch:
        # each member centred on its own hover command, as the flown policy is on the hover
        # it measures after take-off (a heavier or weaker drone stays balanced)
        return PopulationLowLevelBatch(env, draw(n), seed=batch_seed, redraw=draw, hover_pwm=hover_pwm,
                                       nominal=named.model, member_hover=True)

    return Simulation(batch=batch, rollout=lowlevel_nominal_rollout(named, hover_pwm))
