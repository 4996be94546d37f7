"""A population of drones around a calibrated model, and batched flights of it.

Reality is one drone whose constants are known only to within the calibration's uncertainty
and that changes from flight to flight (battery, a worn motor).  A gain set or policy that
only works on the calibrated model's exact numbers does not transfer; judged across a
population around it, it might.  Each member draws (uniform, independently, seeded):

- mass ×(1 ± ``mass``), the thrust map (rotor speed per command) ×(1 ± ``thrust_map``),
- each motor's trim ×(1 ± ``trim``) (on top of the model's),
- a motor lag τ in [0, ``motor_tau_max``] s,
- the linear drag k ×(1 ± ``drag``) of the model's (or in [0, ``drag_k_max``] s⁻¹ when it
  has none),
- the battery at rest in [``v_rest_lo``, ``v_rest_hi``] V (felt where the model has the
  battery effect on),
- the state estimate's error (:mod:`cfrl.sim.estimator`): a wandering position offset of RMS
  in [0, ``est_sd_xy_max``] m along x and y and [0, ``est_sd_z_max``] m along z, correlation
  time ``est_tau_s`` (drawn from its own stream, so the airframes are those drawn without it).

The spreads default to a few times what the five real flights show between days (the hover
command moves ±3 %, the motors' relative commands ±5–10 %, the rest voltage 3.97–4.16 V).
Member 0 is the model itself.

A member must be able to fly at all: drawn independently, mass and thrust map compound, and
around a calibrated Crazyflie 2.1 many draws could not hover on full command (see
:func:`hover_headroom`: the firmware's battery compensation writes at most 3.03 V (the
quadratic curve) or 3.08 V (the cubic of 2025.12) to a motor whatever the battery above that,
and the real drone hovered a few % below it).  No gain set or policy can fly such a drone,
and the real one flew every shared flight, so a draw with less hover headroom than
``Spread.min_headroom`` is drawn again (``Population.redrawn`` counts them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cfrl.control.setpoint import Setpoint
from cfrl.errors import ConfigError
from cfrl.model import CF2X, GRAVITY
from cfrl.sim.effects import PWM_MAX, Effects, compensate, fw_motor_voltage
from cfrl.sim.effects_loop import EffectsStep
from cfrl.sim.estimator import NONE as NO_ESTIMATOR_ERROR
from cfrl.sim.estimator import EstimatorError, wander
from cfrl.sim.kernel import ClosedLoop, Recording

if TYPE_CHECKING:
    from cfrl.sim.models import NamedModel


@dataclass(frozen=True)
class Spread:
    """How far population members stray from the model (see the module notes)."""

    mass: float = 0.05
    thrust_map: float = 0.03
    trim: float = 0.05
    motor_tau_max: float = 0.03
    drag: float = 0.5
    drag_k_max: float = 0.5
    v_rest_lo: float = 3.7
    v_rest_hi: float = 4.2
    min_headroom: float = 0.02
    """A member whose :func:`hover_headroom` at the end of a ``headroom_at_s`` flight is below
    this is drawn again.  2 %: below the least the real drone flew with.  Its mean motor
    command sat 3.7–8.7 % below the compensated ceiling at its mean battery voltage over the
    five shared flights under the cubic compensation of the firmware they ran (2025.12.1), and
    2.1–7.0 % under the older quadratic one (the identified model's ``flights`` table)."""
    headroom_at_s: float = 13.0
    """Flight time at which the headroom is judged, s: the end of the report's helix after its
    3 s settle hover (the longest flight the population flies), the battery at its lowest."""
    est_sd_xy_max: float = 0.03
    """Most RMS x/y estimate error, m: the real drone's was 11–29 mm over the shared flights
    (``bench/results/estimator_error.json``), so members range from none to the worst."""
    est_sd_z_max: float = 0.01
    """Most RMS z estimate error, m: the real drone's 0.6–1.4 mm on the PID flights, 8 mm on the
    Mellinger trefoil."""
    est_tau_s: float = 1.3
    """Correlation time of the estimate error, s: the median over the shared flights' x and y
    (0.5–2 s, one flight 12–14 s)."""

    def to_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Population:
    """``models`` and ``effects``, one each per member (member 0 the nominal model)."""

    models: list[CF2X]
    effects: list[Effects]
    seed: int
    spread: Spread
    redrawn: int = 0
    """Draws that could not hover (see :func:`hover_headroom`) and were drawn again."""
    estimator: tuple[EstimatorError, ...] = ()
    """Each member's state-estimate error (empty: none)."""
    ids: tuple[int, ...] = ()
    """Each member's id, which picks its estimate-error sequence (empty: 0 … N−1); two copies of
    one member flown with different gains share it."""

    def __len__(self) -> int:
        return len(self.models)

    def take(self, idx: np.ndarray) -> Population:
        """The members at ``idx``."""
        return Population([self.models[i] for i in idx], [self.effects[i] for i in idx], self.seed,
                          self.spread, self.redrawn,
                          tuple(self.estimator[i] for i in idx) if self.estimator else (),
                          tuple(self.member_ids[i] for i in idx))

    def twice(self) -> Population:
        """Every member twice (the first N, then the same N again), e.g. to fly two gain sets."""
        return Population(self.models * 2, self.effects * 2, self.seed, self.spread, self.redrawn,
                          self.estimator * 2, self.member_ids * 2)

    @property
    def member_ids(self) -> tuple[int, ...]:
        return self.ids or tuple(range(len(self.models)))

    def estimate_error(self, steps: int, dt: float) -> np.ndarray | None:
        """The members' position-estimate offsets (steps, N, 3) m over ``steps`` steps of ``dt``
        s, or None where no member has one."""
        if not any(e.any for e in self.estimator):
            return None
        return wander(self.estimator, self.member_ids, self.seed, steps, dt)


def hover_headroom(model: CF2X, effects: Effects, t_s: float = 0.0) -> float:
    """How far below the most it can get its weakest motor hovers, ``t_s`` s into a flight:
    (the highest ratio the firmware can write) / (the ratio that motor needs) − 1.

    Hovering, each rotor carries a quarter of the weight: through the model's rotor map that
    is rotor speed √(m·g / 4 k_f), whose PWM the rotor must see; with a thrust curve
    (``thrust_curve_k`` k > 0) the motor voltage at which k times the stand cubic gives it.  A
    motor of trim τ needs 1/τ of that, and with the battery effect the ratio ``seen · v_ref / V``
    at the loaded battery voltage V (which itself sags with the mean command).  The ceiling is
    65535, or with the firmware's compensation the ratio of a full command at V, capped at
    65535: ``65535 · fw_volts(60 g) / V`` (3.03 V on the motor) with the quadratic curve, the
    voltage of ``THRUST_MAX`` (0.12 N) on the stand cubic with the cubic (``motors.c``).
    Negative: the drone cannot hover."""
    quarter = model.mass * GRAVITY / 4.0
    if effects.thrust_curve_k > 0.0:
        volts_needed = float(fw_motor_voltage(np.array(quarter / effects.thrust_curve_k)))
        seen = volts_needed * PWM_MAX / effects.v_ref
    else:
        seen = (np.sqrt(quarter / model.kf) - model.pwm2rpm_const) / model.pwm2rpm_scale
    need = seen / np.asarray(effects.motor_trim, dtype=float)
    # the firmware compensates with the battery model's voltage whether or not the rotors feel
    # it (as :func:`run`); the sag is r_load V per unit of mean command, a contraction that a
    # few rounds converge
    ratio, volts = need, effects.v_rest
    for _ in range(20):
        volts = effects.v_rest - effects.r_load * float(ratio.mean()) / 65536.0 - effects.drop_per_s * t_s
        ratio = need * effects.v_ref / max(volts, 1e-3) if effects.battery else need
    ceiling = PWM_MAX
    if effects.compensation:
        full = compensate(np.full((1, 4), PWM_MAX), np.array([max(volts, 1e-3)]), effects.compensation_curve)
        ceiling = float(full.max())
    return float(ceiling / ratio.max() - 1.0)


def sample(model: CF2X, effects: Effects, n: int, seed: int = 0, spread: Spread = Spread(),
           randomize: bool = True) -> Population:
    """``n`` members around ``model`` with ``effects`` (all the nominal one unless
    ``randomize``); a draw that cannot hover with ``spread.min_headroom`` is drawn again (the
    nominal member 0 is kept whatever its headroom)."""
    if n < 1:
        raise ConfigError("a population needs at least one member")
    rng = np.random.default_rng(seed)
    models, effs = [model], [effects]
    redrawn = 0
    while len(models) < n:
        if not randomize:
            models.append(model)
            effs.append(effects)
            continue
        if redrawn > 100 * n:
            raise ConfigError(f"model {model.name!r}: fewer than 1 in 100 drones around it can hover "
                              f"with {100 * spread.min_headroom:g} % headroom (its own: "
                              f"{100 * hover_headroom(model, effects, spread.headroom_at_s):.1f} %)")
        u = lambda w: 1.0 + rng.uniform(-w, w)  # noqa: E731
        s = u(spread.thrust_map)
        m = model.replace(mass=model.mass * u(spread.mass),
                          pwm2rpm_scale=model.pwm2rpm_scale * s, pwm2rpm_const=model.pwm2rpm_const * s,
                          thrust2weight=model.thrust2weight * s * s,
                          motor_tau=float(rng.uniform(0.0, spread.motor_tau_max)))
        trim = tuple(float(t * u(spread.trim)) for t in effects.motor_trim)
        k = effects.drag_k * u(spread.drag) if effects.drag_k > 0 \
            else float(rng.uniform(0, spread.drag_k_max))
        # a thrust-curve model's rotors follow k · the stand cubic, not the map: the same
        # spread in rotor speed is s² in its thrust
        e = dataclasses.replace(effects, motor_trim=trim, drag_k=k,  # type: ignore[arg-type]
                                v_rest=float(rng.uniform(spread.v_rest_lo, spread.v_rest_hi)),
                                thrust_curve_k=effects.thrust_curve_k * s * s)
        if hover_headroom(m, e, spread.headroom_at_s) < spread.min_headroom:
            redrawn += 1
            continue
        models.append(m)
        effs.append(e)
    if not randomize:
        return Population(models, effs, seed, spread, redrawn)
    est_rng = np.random.default_rng([seed, 1])
    est = (NO_ESTIMATOR_ERROR,) + tuple(
        EstimatorError(float(est_rng.uniform(0.0, spread.est_sd_xy_max)),
                       float(est_rng.uniform(0.0, spread.est_sd_z_max)), spread.est_tau_s)
        for _ in range(n - 1))
    return Population(models, effs, seed, spread, redrawn, est)


def run(loop: ClosedLoop, steps: int, setpoint: Callable[[int], Setpoint], effects: list[Effects],
        models: list[CF2X], record: bool = True,
        vbat: Callable[[int], np.ndarray] | None = None,
        pos_error: np.ndarray | None = None, vel_error: np.ndarray | None = None,
        att_error: np.ndarray | None = None) -> Recording:
    """The kernel's ``steps`` with ``effects`` between its command and its physics: the battery
    voltage from ``vbat(k)`` (N,) V when given, else each member's battery model; the
    controllers see the position plus ``pos_error[k]`` (steps, N, 3) m when given
    (:meth:`Population.estimate_error`), the velocity plus ``vel_error[k]`` (steps, N, 3) m/s
    and the attitude turned by ``att_error[k]`` (steps, N, 4) quaternions
    (:meth:`ClosedLoop.command`).  Like :meth:`ClosedLoop.run`; ``pwm`` holds the ratios the
    firmware would write."""
    n = loop.n
    fx = EffectsStep(loop, models, effects)
    keep = steps if record else 1
    rec = Recording(np.empty((keep, n, 3)), np.empty((keep, n, 3)), np.empty((keep, n, 4)),
                    np.empty((keep, n, 3)), np.empty((keep, n, 4)))
    with np.errstate(all="ignore"):
        for k in range(steps):
            s = loop.state()
            j = k if record else 0
            rec.pos[j], rec.vel[j], rec.quat[j], rec.omega[j] = s.pos, s.vel, s.quat, s.omega
            u = loop.command(setpoint(k), *(None if e is None else e[k]
                                            for e in (pos_error, vel_error, att_error)))
            ratio, _ = fx.step(u, None if vbat is None else vbat(k), t_s=k * loop.dt)
            rec.pwm[j] = ratio
    return rec


def redraw_members(named: NamedModel, randomize: bool, seed: int,
                   spread: Spread | None = None) -> Callable[[int], Population]:
    """Fresh members for new training episodes: with ``randomize`` each call draws new ones
    (seeded from the training seed), else copies of the model itself."""
    spread = spread or Spread()
    rng = np.random.default_rng([seed, 19])

    def draw(k: int) -> Population:
        if not randomize:
            return sample(named.model, named.effects, k, 0, spread, False)
        # member 0 of a sample is the model itself: draw k + 1 and keep the random ones
        pop = sample(named.model, named.effects, k + 1, int(rng.integers(2**31)), spread, True)
        return pop.take(np.arange(1, k + 1))

    return draw
