"""The closed-loop kernel: every simulation path on it, equal to what they flew before it.

``data/closed_loop_ref.npz`` was recorded at commit 6235d73, before the kernel, by each path's
own loop (``fly``, ``fly_batch``, the tuning flights, the hover batch, the fast replay) with
``data/capture_closed_loop_ref.py``; the scenarios below fly the same things through the
kernel.  (A deliberate change of the controllers or the physics changes these flights: rerun
that script, which now flies them on the kernel, and say why in the commit.)  Equal means within 1e-12 m: the
kernel performs the same floating-point operations, so the only room left is the order of a
few additions.  The replay in the reference flew a 2 ms physics step, so it is compared at
``ticks_per_step=2``; the replay default is now the firmware's 1 ms step (checked against the
simulated Crazyflie itself in the last test).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.setpoint import Setpoint
from cfrl.control.trajectories import Circle, Helix
from cfrl.errors import ConfigError
from cfrl.model import DEFAULT_MODEL
from cfrl.realdata import head, load_flight, shared_flight
from cfrl.rl.hover.batch import HoverBatch
from cfrl.rl.hover.config import ForceStep, HoverEnvConfig
from cfrl.rl.tune.config import TuneEnvConfig
from cfrl.rl.tune.env import TuningFlights
from cfrl.sim.aero import AeroOptions
from cfrl.sim.closed_loop import fly, fly_batch
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.replay import replay_flight
from cfrl.sim.state import hover_state

REF = np.load(Path(__file__).parent / "data" / "closed_loop_ref.npz")
TOL_M = 1e-12


def _same(key: str, got: np.ndarray, tol: float = TOL_M) -> None:
    want = REF[key]
    assert got.shape == want.shape, key
    np.testing.assert_allclose(got, want, rtol=0.0, atol=tol, err_msg=key)


def test_fly_equals_the_loop_before_the_kernel() -> None:
    tr = fly(Helix(), duration=3.0)
    _same("fly_mel_pos", tr.pos)
    # PWM counts are integers before and after: exactly equal
    _same("fly_mel_pwm", tr.pwm, 0.0)
    tr = fly(Helix(), duration=3.0, controller="pid")
    _same("fly_pid_pos", tr.pos)
    _same("fly_pid_pwm", tr.pwm, 0.0)
    lag = DEFAULT_MODEL.replace(motor_tau=0.03, name="lag")
    _same("fly_aero_pos", fly(Circle(), duration=2.0, model=lag,
                              aero=AeroOptions(ground_effect=True, drag=True)).pos)


def _four_gain_sets():
    return [dataclasses.replace(FIRMWARE_DEFAULTS, kp_xy=0.4 * (1 + 0.3 * i), kR_xy=70000 * (1 - 0.1 * i))
            for i in range(4)]


def test_fly_batch_and_tuning_flights_equal_the_loops_before() -> None:
    tr = fly_batch(Circle(), _four_gain_sets(), 4, duration=2.0)
    _same("batch_pos", tr.pos)
    _same("batch_pwm", tr.pwm, 0.0)
    res = TuningFlights(TuneEnvConfig(flight_s=1.0)).fly(REF["tune_acts"], REF["tune_starts"])
    _same("tune_reward", res.reward, 1e-9)  # cm²: 1e-12 m of position is ~1e-9 cm² here
    _same("tune_rmse", res.rmse_m)


@pytest.mark.parametrize("approach", ["closed-loop", "open-loop", "pure-rl", "discrete"])
def test_hover_batch_equals_the_loop_before(approach: str) -> None:
    cfg = HoverEnvConfig(approach=approach, disturbance=(ForceStep(0.1, 0.3, (0.02, 0.0, 0.0)),))
    hb = HoverBatch(cfg, n=3, seed=1)
    hb.reset(np.ones(3, bool))
    rng = np.random.default_rng(5)
    rews = []
    for i in range(6):
        if approach == "discrete":
            a = rng.integers(0, 7, 3)
        else:
            a = rng.uniform(-1, 1, (3, 4 if approach == "pure-rl" else 3))
        rews.append(hb.step(a)[1])
        if i == 2:  # one row starts over mid-way: per-row reset
            hb.reset(np.array([True, False, False]))
    _same(f"hover_{approach}_pos", np.array([hb.phys.state().pos]))
    _same(f"hover_{approach}_rew", np.array(rews), 1e-11)  # m², |pos| ~1 m: 2·1e-12·1 m


def test_replay_at_2ms_equals_the_fast_path_before() -> None:
    fl = head(load_flight(shared_flight("circle")), 5.0)
    _same("replay_pid_pos", replay_flight(fl, ticks_per_step=2).pos)
    _same("replay_mel_pos", replay_flight(fl, controller="mellinger", ticks_per_step=2).pos)


def test_per_drone_models_fly_as_each_model_alone() -> None:
    """A batch of two airframes flies each as a batch of one of that airframe would."""
    heavy = DEFAULT_MODEL.replace(mass=0.032, motor_tau=0.02, name="heavy")
    both = fly_batch(Circle(), FIRMWARE_DEFAULTS, 2, duration=1.0, model=[DEFAULT_MODEL, heavy])
    for j, m in enumerate((DEFAULT_MODEL, heavy)):
        alone = fly_batch(Circle(), FIRMWARE_DEFAULTS, 2, duration=1.0, model=m)
        np.testing.assert_allclose(both.pos[:, j], alone.pos[:, 0], rtol=0.0, atol=TOL_M)
    # and they differ: 3 g more to lift sags the heavy one below the light one at first
    assert both.pos[100, 1, 2] < both.pos[100, 0, 2] - 1e-4


def test_frozen_rows_stay_and_reset_rows_start_over() -> None:
    # four drones: no per-drone array may be mistaken for a per-axis one (3)
    loop = ClosedLoop(4)
    start = hover_state(np.array([0.0, 0.0, 1.0]), n=4)
    loop.set_state(start)
    sp = Setpoint(pos=np.array([[0.3, 0.0, 1.0]] * 4))
    for _ in range(50):
        loop.step(sp)
    snap = loop.snapshot()
    for _ in range(50):
        loop.step(sp)
    loop.restore(snap, np.array([True, False, False, False]))
    assert np.array_equal(loop.state().pos[0], snap.state.pos[0])
    assert not np.array_equal(loop.state().pos[1], snap.state.pos[1])
    loop.reset(np.array([False, False, True, False]), hover_state(np.array([0.0, 0.0, 1.0]), n=4))
    assert np.array_equal(loop.state().pos[2], [0.0, 0.0, 1.0])
    assert loop.stabs[0].mel.i_error_x[2] == 0.0 and loop.stabs[0].mel.i_error_x[1] != 0.0


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError):
        ClosedLoop(0)
    with pytest.raises(ConfigError):
        ClosedLoop(2, ticks_per_step=3)
    with pytest.raises(ConfigError):
        ClosedLoop(2, model=[DEFAULT_MODEL])


TREFOIL = "nanobench_B9_trefoil_fast_rep12.csv"
TREFOIL_S = 9.0
"""Seconds of the trefoil replayed: idle, take-off, hover and the start of the figure."""


@pytest.fixture
def sim_eeprom(tmp_path, monkeypatch):
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))


def test_fast_replay_flies_what_the_simulated_crazyflie_flies(sim_eeprom) -> None:
    """A Mellinger flight with a calibrated model (thrust map 0.75): the fast path and the
    simulated Crazyflie behind cflib (its own 1 kHz loop, 1 ms physics) fly the same path.

    The 2 ms scheme the fast path had before could not take off with this model (it rose a
    few cm and fell back); the same check at ``ticks_per_step=2`` shows it.
    """
    from cfrl.realdata.paths import real_flights_dir
    from cfrl.services.realdata import replay

    path = real_flights_dir() / TREFOIL
    args = {"controller": "mellinger", "model": "nanobench-cf21", "seconds": TREFOIL_S}
    fast = replay(path, fast=True, **args)
    link = replay(path, **args)
    flight = fast.flights[0]
    m = flight.setpoint.active
    p_fast, p_link = fast.traces["sim"].pos[m], link.traces["sim"].pos[m]
    # both fly: up to the setpoint's ~1 m within 15 cm
    assert p_fast[-1, 2] == pytest.approx(flight.setpoint.pos[m][-1, 2], abs=0.15)
    # the link's drone flies on its Lighthouse estimate (mm noise) and its setpoints arrive on
    # the 10 ms radio clock, not at the recorded instants: a few cm at most apart (measured
    # 1 cm RMS on the PID circle's take-off, see tests/services/test_realdata.py)
    d = p_link - p_fast
    rms = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    assert rms < 0.03, rms
    # and the earlier 2 ms fast path did not fly this (it never climbed past 0.4 m)
    from cfrl.sim.models import load_named
    from cfrl.sim.replay import replay_flight

    named = load_named("nanobench-cf21")
    old = replay_flight(flight, [named.model], "mellinger", aero=named.aero, ticks_per_step=2).single()
    assert old.pos[m][:, 2].max() < 0.5 < p_fast[:, 2].max(), old.pos[m][:, 2].max()


def _circle_rms(model, ticks_per_step: int) -> float:
    circle = Circle(radius=0.3, duration=5.0, z0=0.5)
    loop = ClosedLoop(1, "mellinger", model=model, ticks_per_step=ticks_per_step)
    loop.set_state(hover_state(circle.sample(0.0)[0], model))
    steps = int(round(5.0 / loop.dt))
    p, v, a = circle.sample(np.arange(steps) * loop.dt)
    rec = loop.run(steps, lambda k: Setpoint(pos=p[k].tolist(), vel=v[k].tolist(), acc=a[k].tolist()))
    return float(np.sqrt(np.mean(np.sum((rec.pos[:, 0] - p) ** 2, axis=1))))


def test_a_weak_thrust_map_needs_the_1ms_loop() -> None:
    """Why replays, and tuning on a calibrated model, fly 1 ms steps: with the thrust map of
    the shipped calibrated model (0.75) the Mellinger flies the training circle on 1 ms steps
    (measured 0.11 m RMS, mostly the z sag its slow integrator works off) but not on 2 ms
    steps (measured 0.64 m), while the default airframe flies both alike (0.02 m)."""
    from cfrl.rl.tune.config import TuneEnvConfig
    from cfrl.sim.calibrate import model_for

    weak = model_for({"thrust_map_scale": 0.75})
    assert _circle_rms(weak, 1) < 0.2 < 0.4 < _circle_rms(weak, 2)
    assert abs(_circle_rms(DEFAULT_MODEL, 1) - _circle_rms(DEFAULT_MODEL, 2)) < 0.005
    assert TuneEnvConfig().physics_ticks == 2
    assert TuneEnvConfig(model="nanobench-cf21").physics_ticks == 1
    assert TuneEnvConfig(model="nanobench-cf21", ticks_per_step=2).physics_ticks == 2
    # the hover envs likewise: 2 ms for the default airframe, 1 ms for another
    assert HoverBatch(HoverEnvConfig(), n=1).dt == pytest.approx(0.002)
    assert HoverBatch(HoverEnvConfig(), n=1, model=weak).dt == pytest.approx(0.001)


def test_both_replay_paths_fly_the_flights_own_estimate_error(sim_eeprom) -> None:
    """``--estimate-error`` on the slow helix's first 12 s (PID, the fitted model): the link's
    drone, reading the error from its track file, flies what the fast path flies with it, and
    not what either flies without it."""
    from cfrl.realdata.paths import real_flights_dir
    from cfrl.services.realdata import replay

    path = real_flights_dir() / "nanobench_B5_helix_slow_rep1.csv"
    args = {"model": "nanobench-cf21-fwcal", "seconds": 12.0}
    fast = replay(path, fast=True, **args)
    fast_e = replay(path, fast=True, estimate_error=True, **args)
    link_e = replay(path, estimate_error=True, **args)
    m = fast.flights[0].setpoint.active

    def rms(a, b) -> float:
        d = a.traces["sim"].pos[m] - b.traces["sim"].pos[m]
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))

    # as the plain paths agree (a few cm, the link's Lighthouse noise and radio clock)
    assert rms(link_e, fast_e) < 0.03
    assert rms(link_e, fast_e) < rms(link_e, fast), (rms(link_e, fast_e), rms(link_e, fast))
    assert link_e.summary["estimate_error"] and "estimate_error=" in link_e.summary["uri"]
