"""The population around a calibrated model: only drones that can hover are drawn."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.setpoint import Setpoint
from cfrl.errors import ConfigError
from cfrl.model import DEFAULT_MODEL
from cfrl.sim.effects import Effects
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.models import load_named
from cfrl.sim.population import Spread, hover_headroom, run, sample
from cfrl.sim.state import hover_state

# The firmware's voltage for a full command (motors.c up to 2025.02: volts = -0.0006239·t² +
# 0.088·t with t = 65535 / 65536 · 60 g).
_T = 65535 / 65536 * 60.0
FULL_COMMAND_V = -0.0006239 * _T**2 + 0.088 * _T
MODEL_FILE = Path(__file__).resolve().parents[2] / "policies" / "models" / "nanobench-cf21-id.json"


def _with_headroom(name: str, target: float):
    """The calibrated model made heavier or lighter until its 4 s hover headroom is ``target``."""
    named = load_named(name)
    lo, hi = 0.5 * named.model.mass, 2.0 * named.model.mass
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if hover_headroom(named.model.replace(mass=mid), named.effects, 4.0) > target:
            lo = mid
        else:
            hi = mid
    return named.model.replace(mass=lo), named.effects


@pytest.mark.parametrize("name", ["nanobench-cf21-id", "nanobench-cf21-fwcal"])
def test_the_headroom_says_which_drones_can_hover(name):
    # the simulation, not the formula, decides: both hover at 0.5 m with the firmware defaults
    # for 4 s; just under the compensated ceiling the drone sinks to the floor, just over it
    # holds (lower than asked: its z loop needs a large error to command near full thrust)
    (weak, fx), (ok, _) = _with_headroom(name, -0.015), _with_headroom(name, 0.015)
    loop = ClosedLoop(2, "mellinger", [FIRMWARE_DEFAULTS] * 2, [weak, ok], ticks_per_step=1)
    st = hover_state(np.array([0.0, 0.0, 0.5]), weak, 2)
    st.rpm[:] = np.reshape(np.asarray(loop.physics.params.hover_rpm), (-1, 1))
    loop.set_state(st)
    steps = int(round(4.0 / loop.dt))
    rec = run(loop, steps, lambda k: Setpoint(pos=np.array([0.0, 0.0, 0.5])), [fx, fx], [weak, ok])
    loop.close()
    z = rec.pos[:, :, 2]
    assert z[-1, 0] < 0.05, "a drone without headroom cannot stay up"
    assert z[-int(1.0 / loop.dt):, 1].min() > 0.2, "a drone with 1.5 % headroom hovers"


def test_the_ceiling_is_the_firmwares_full_command_voltage():
    # no battery sag on the rotors, a fixed 3.8 V for the firmware: by hand
    e = Effects(compensation=True, v_rest=3.8, r_load=0.0, drop_per_s=0.0)
    m = DEFAULT_MODEL
    need = (math.sqrt(m.mass * 9.81 / (4 * m.kf)) - m.pwm2rpm_const) / m.pwm2rpm_scale
    assert hover_headroom(m, e) == pytest.approx(65535 * FULL_COMMAND_V / 3.8 / need - 1, rel=1e-9)
    assert hover_headroom(m, Effects()) == pytest.approx(65535 / need - 1, rel=1e-9)
    # a worn motor (trim 0.9) needs 1/0.9 of the command and sets the headroom
    worn = Effects(motor_trim=(1.0, 0.9, 1.0, 1.0))
    assert hover_headroom(m, worn) == pytest.approx(65535 * 0.9 / need - 1, rel=1e-9)


def test_the_real_drone_flew_with_more_than_the_minimum_headroom():
    # the shared flights' mean motor command against the compensated ceiling at their mean
    # battery voltage (the identified model's table of the real logs), under the quadratic
    # curve and under the cubic of the firmware the flights ran (2025.12.1: a full command is
    # THRUST_MAX = 0.12 N per motor on Bitcraze's stand cubic, whose root by numpy here)
    flights = json.loads(MODEL_FILE.read_text())["flights"]
    real = [65535 * FULL_COMMAND_V / f["mean_vbat"] / f["mean_pwm"] - 1 for f in flights.values()]
    cubic_v = next(r.real for r in np.roots([0.006776789303971145, -0.026792504967750107,
                                             0.06523793527519485, -0.02476537915958403 - 0.12])
                   if abs(r.imag) < 1e-9)
    real_cubic = [65535 * cubic_v / f["mean_vbat"] / f["mean_pwm"] - 1 for f in flights.values()]
    assert len(real) == 5 and min(real) >= Spread().min_headroom
    assert min(real_cubic) > min(real) >= Spread().min_headroom
    # and the calibrated model itself hovers with about what the real drone had
    named = load_named("nanobench-cf21-id")
    assert min(real) <= hover_headroom(named.model, named.effects, 13.0) <= max(real)


def test_the_population_holds_only_drones_that_can_hover():
    named = load_named("nanobench-cf21-id")
    sp = Spread()
    pop = sample(named.model, named.effects, 60, seed=4, spread=sp)
    heads = [hover_headroom(m, e, sp.headroom_at_s) for m, e in zip(pop.models, pop.effects, strict=True)]
    assert len(pop) == 60 and min(heads[1:]) >= sp.min_headroom
    # around this model many independent draws cannot hover; they were drawn again, counted
    assert pop.redrawn > 10
    again = sample(named.model, named.effects, 60, seed=4, spread=sp)
    assert again.models == pop.models and again.redrawn == pop.redrawn
    # the widths still hold for every member kept
    mass = np.array([m.mass for m in pop.models]) / named.model.mass
    assert np.all(np.abs(mass - 1) <= sp.mass) and mass.std() > 0
    # with the rule off (any headroom), the same seed keeps the draws that cannot hover
    loose = sample(named.model, named.effects, 60, seed=4, spread=Spread(min_headroom=-1.0))
    assert loose.redrawn == 0
    assert min(hover_headroom(m, e, 13.0) for m, e in zip(loose.models, loose.effects, strict=True)) < 0


def test_a_model_that_cannot_hover_has_no_population():
    named = load_named("nanobench-cf21-id")
    heavy = named.model.replace(mass=1.3 * named.model.mass)
    with pytest.raises(ConfigError, match="can hover"):
        sample(heavy, named.effects, 5, seed=0)
    assert len(sample(heavy, named.effects, 5, seed=0, randomize=False)) == 5


def test_members_draw_an_estimate_error_without_changing_their_airframes():
    named = load_named("nanobench-cf21-id")
    sp = Spread()
    pop = sample(named.model, named.effects, 40, seed=2, spread=sp)
    plain = sample(named.model, named.effects, 40, seed=2, spread=Spread(est_sd_xy_max=0.0, est_sd_z_max=0.0))
    assert pop.models == plain.models and pop.effects == plain.effects
    assert not pop.estimator[0].any and all(e.any for e in pop.estimator[1:])
    assert all(0 <= e.sd_xy_m <= sp.est_sd_xy_max and 0 <= e.sd_z_m <= sp.est_sd_z_max
               and e.tau_s == sp.est_tau_s for e in pop.estimator[1:])
    err = pop.estimate_error(3000, 1e-3)
    assert err.shape == (3000, 40, 3) and not err[:, 0].any()
    # two copies of the population (two gain sets) see the same estimate error
    both = pop.twice().estimate_error(3000, 1e-3)
    assert np.array_equal(both[:, :40], err) and np.array_equal(both[:, 40:], err)
    assert plain.estimate_error(3000, 1e-3) is None
    assert sample(named.model, named.effects, 3, randomize=False).estimate_error(10, 1e-3) is None


def test_a_thrust_curve_members_thrust_spreads_as_the_square_of_its_rotor_speed():
    # thrust ∝ rotor speed²: a member whose rotor-speed map is s times the model's has s² its
    # thrust-curve scale (a curve model's rotors follow the curve, not the map)
    named = load_named("nanobench-cf21-fwcal")
    pop = sample(named.model, named.effects, 30, seed=5)
    s = np.array([m.pwm2rpm_scale for m in pop.models]) / named.model.pwm2rpm_scale
    k = np.array([e.thrust_curve_k for e in pop.effects]) / named.effects.thrust_curve_k
    assert np.allclose(k, s * s, rtol=1e-12) and s.std() > 0
