"""Feed-forward from a model (cfrl.sim.trim) against the physics worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.trajectories import Helix
from cfrl.errors import ConfigError
from cfrl.model import GRAVITY
from cfrl.sim.closed_loop import fly_named
from cfrl.sim.effects import FW_THRUST_MAX_N, PWM_MAX
from cfrl.sim.models import load_named
from cfrl.sim.trim import feed_forward

FWCAL = "nanobench-cf21-fwcal"


def test_hover_command_of_a_thrust_curve_model_is_its_weight_over_the_command_slope() -> None:
    # With the 2025.12 cubic compensation a command u asks each motor for u/65535·THRUST_MAX
    # newtons, and the thrust-curve model gives k times that (below the cap): the hover
    # command is m·g / (4·k·THRUST_MAX / 65535), whatever the battery.
    named = load_named(FWCAL)
    k = named.effects.thrust_curve_k
    assert named.effects.compensation and named.effects.compensation_curve == "cubic" and k > 0
    by_hand = named.model.mass * GRAVITY * PWM_MAX / (4.0 * k * FW_THRUST_MAX_N)
    ff = feed_forward(named)
    assert ff.hover_command == pytest.approx(by_hand, rel=2e-4)
    # the firmware's feed-forward massThrust·mass·g is then exactly that command
    assert ff.mass == named.model.mass
    assert ff.mass_thrust * ff.mass * GRAVITY == pytest.approx(ff.hover_command, rel=1e-12)
    assert ff.pid_thrust_base == round(ff.hover_command)
    trimmed = ff.apply(FIRMWARE_DEFAULTS)
    assert (trimmed.mass, trimmed.massThrust) == (ff.mass, ff.mass_thrust)
    assert trimmed.replace(mass=FIRMWARE_DEFAULTS.mass, massThrust=FIRMWARE_DEFAULTS.massThrust) \
        == FIRMWARE_DEFAULTS


def test_cf2x_hover_command_is_the_rotor_map_at_a_quarter_of_the_weight() -> None:
    named = load_named("cf2x")
    m = named.model
    rpm = np.sqrt(m.mass * GRAVITY / 4.0 / m.kf)
    assert feed_forward(named).hover_command == pytest.approx(
        (rpm - m.pwm2rpm_const) / m.pwm2rpm_scale, rel=1e-9)


def test_the_trim_removes_the_sag_of_the_real_airframe() -> None:
    # The real Mellinger flight B9 holds 9.6 cm under its setpoint on the firmware's default
    # feed-forward; the model reproduces that sag, and its own trim removes it.
    named = load_named(FWCAL)
    helix = Helix(radius=0.3, height=0.5, duration=10.0)
    base = fly_named(helix, FIRMWARE_DEFAULTS, named, settle_s=3.0)
    trimmed = fly_named(helix, feed_forward(named).apply(FIRMWARE_DEFAULTS), named, settle_s=3.0)
    sag = float(np.mean(base.ref[:, 2] - base.pos[:, 2]))
    assert 0.07 < sag < 0.13
    err = trimmed.pos - trimmed.ref
    assert abs(float(np.mean(err[:, 2]))) < 0.002
    assert np.sqrt(np.mean(err**2, axis=0)).max() < 0.01


def test_a_model_that_cannot_hover_has_no_trim() -> None:
    import dataclasses

    named = load_named(FWCAL)
    weak = dataclasses.replace(named, effects=dataclasses.replace(named.effects, thrust_curve_k=0.2))
    with pytest.raises(ConfigError, match="cannot hover"):
        feed_forward(weak)
