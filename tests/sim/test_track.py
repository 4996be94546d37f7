"""A reference flight in one compiled call (:mod:`cfrl.sim.track`) against the Python loop it
replaces: the same bits, and the loop left as the step-by-step flight leaves it.

The step-by-step flight is the kernel's own :meth:`ClosedLoop.command` and
:meth:`ClosedLoop.step`, the tuner's loop before the compiled one; the drones cover per-drone
gains and airframes, motor lag, ground effect and drag, one resting on the floor, one spinning,
and gains whose PWM is NaN (flown through ``nan_to_num``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.setpoint import Setpoint
from cfrl.control.trajectories import Circle
from cfrl.model import DEFAULT_MODEL
from cfrl.rl.tune.config import get_config
from cfrl.rl.tune.env import TuningFlights
from cfrl.sim import fused
from cfrl.sim.aero import AeroOptions
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.state import hover_state
from cfrl.sim.track import can_track, track

pytestmark = pytest.mark.skipif(not fused.AVAILABLE, reason="numba is not installed")
N = 6
STEPS = 400


def _loop(ticks: int) -> ClosedLoop:
    gains = [dataclasses.replace(FIRMWARE_DEFAULTS, kp_xy=0.4 * (1 + 0.3 * i), kR_xy=70000 * (1 - 0.1 * i),
                                 kd_omega_rp=200.0 * i) for i in range(N)]
    gains[-1] = dataclasses.replace(FIRMWARE_DEFAULTS, kp_z=np.inf)  # NaN PWM: nan_to_num flies 0
    models = [DEFAULT_MODEL.replace(mass=0.027 + 0.001 * i, motor_tau=0.01 * (i % 3), name=f"m{i}")
              for i in range(N)]
    loop = ClosedLoop(N, "mellinger", gains, models, aero=AeroOptions(ground_effect=True, drag=True),
                      ticks_per_step=ticks)
    s = hover_state(np.array([0.3, 0.0, 0.5]), n=N)
    s.pos[0, 2] = DEFAULT_MODEL.collision_half_height  # one on the floor
    s.rpm[0] = 0.0
    s.omega[2] = (0.3, -0.2, 0.5)  # one spinning
    loop.set_state(s)
    return loop


def _reference(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p, v, a = Circle(radius=0.3, duration=5.0, z0=0.5).sample(np.arange(STEPS) * dt)
    return p, v, a


@pytest.mark.parametrize("ticks", [1, 2])
def test_one_call_flies_the_step_by_step_flight_bit_for_bit(ticks: int) -> None:
    by_step, in_one = _loop(ticks), _loop(ticks)
    assert can_track(in_one)
    p, v, a = _reference(by_step.dt)
    want = []
    nan = np.zeros(N, dtype=bool)
    with np.errstate(all="ignore"):
        for k in range(STEPS):
            pwm = by_step.command(Setpoint(pos=p[k], vel=v[k], acc=a[k]))
            nan |= np.isnan(pwm).any(axis=1)
            by_step.step(None, pwm=np.nan_to_num(pwm))
            want.append(by_step.state().pos.copy())
    got = track(in_one, p, v, a)
    assert nan.tolist() == [False] * (N - 1) + [True]  # the last drone flew NaN commands
    assert got.tobytes() == np.stack(want).tobytes()
    s, t = by_step.state(), in_one.state()
    for f in ("pos", "vel", "quat", "omega", "rpm"):
        assert getattr(s, f).tobytes() == getattr(t, f).tobytes(), f
    assert by_step._mem.tobytes() == in_one._mem.tobytes()
    assert by_step._held.tobytes() == in_one._held.tobytes()
    assert by_step.stabs[0].tick_count == in_one.stabs[0].tick_count == STEPS * ticks
    assert by_step.time == in_one.time and by_step.physics.time == in_one.physics.time
    # and the loop flies on from there as the stepped one does
    sp = Setpoint(pos=(0.0, 0.0, 0.6))
    with np.errstate(all="ignore"):
        assert by_step.step(sp).tobytes() == in_one.step(sp).tobytes()


def test_track_refuses_a_loop_it_cannot_fly() -> None:
    loop = ClosedLoop(2, "mellinger", FIRMWARE_DEFAULTS, fused=False)
    assert not can_track(loop)
    p, v, a = _reference(loop.dt)
    with pytest.raises(ValueError):
        track(loop, p, v, a)


def test_tuning_flights_compiled_are_the_loops_flights() -> None:
    cfg = get_config("report").env
    flights = TuningFlights(cfg, seed=0)
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1.0, 1.0, (12, 12))
    actions[0], actions[1] = 1.0, -1.0  # the gain box's corners
    starts = flights.sample_starts(rng, len(actions))
    one = flights.fly(actions, starts)
    flights.compiled = False
    loop = flights.fly(actions, starts)
    for f in ("reward", "rmse_m", "diverged", "final_obs"):
        assert getattr(one, f).tobytes() == getattr(loop, f).tobytes(), f
