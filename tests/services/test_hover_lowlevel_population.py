"""Low-level hover policies (``rates``, ``pure-rl`` of the ``fast`` config) trained and judged
on a population around a calibrated model (``cfrl train hover --approach rates --config fast
--model NAME --randomize``, ``cfrl eval hover --model NAME --randomize``).

Expectations from outside the code under test: the firmware's compensation curve solved by
hand (a quadratic) for the hover command, the firmware's ``motors.c`` for which commands it
compensates (``motorPowerSet`` replaces the ratio after the compensation), the physics of a
drone held at its hover command, and the manifest a training run wrote for the evaluation.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from training_kit import assert_written_and_judged

from cfrl.cli.main import run
from cfrl.control.power import thrust_to_pwm
from cfrl.errors import ConfigError
from cfrl.model import GRAVITY
from cfrl.rl.hover.lowlevel_config import lowlevel_preset
from cfrl.rl.hover.lowlevel_population import (
    PopulationLowLevelBatch,
    approach_headroom,
    hover_command,
    lowlevel_population_rollout,
)
from cfrl.sim.effects import FW_VOLTS_A, FW_VOLTS_B
from cfrl.sim.models import load_named
from cfrl.sim.population import Spread, sample

MODEL = "nanobench-cf21-id"
# a few hundred transitions, one periodic evaluation, short episodes (the suite's budget)
TINY = dict(n_envs=16, timesteps=512, eval_every=256, eval_steps=20, eval_random_starts=1,
            learning_starts=128, batch_size=64, buffer_size=4096, curriculum_steps=256,
            max_wall_s=600.0, rollout_steps=16, minibatches=2, epochs=1, final_eval_steps=30)


def _hover_need(named) -> float:  # type: ignore[no-untyped-def]
    return thrust_to_pwm(named.model.mass * GRAVITY / 4.0, named.model)


def test_the_hover_command_is_the_firmware_curve_solved_by_hand() -> None:
    """rates (compensated): the rotors see 65535 · volts(t) / V_f · V / v_ref, and with the
    filter settled (V_f = V) that is 65535 · volts(t) / v_ref whatever the battery: solve
    a·t² + b·t = need · v_ref / 65535 for the thrust t (g, 65536 ⇔ 60 g).  pure-rl (not
    compensated): u · V / v_ref with V = v_rest − r_load · u / 65536: solve the quadratic in u."""
    named = load_named(MODEL)
    e, need = named.effects, _hover_need(named)
    volts = need * e.v_ref / 65535.0
    t = (-FW_VOLTS_B + math.sqrt(FW_VOLTS_B ** 2 + 4 * FW_VOLTS_A * volts)) / (2 * FW_VOLTS_A)
    assert hover_command("rates", named.model, e) == pytest.approx(t / 60.0 * 65536.0, rel=1e-9)
    # u·v_rest − r_load·u²/65536 = need·v_ref  →  (r_load/65536)·u² − v_rest·u + need·v_ref = 0
    a, b, c = e.r_load / 65536.0, -e.v_rest, need * e.v_ref
    u = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert hover_command("pure-rl", named.model, e) == pytest.approx(u, rel=1e-9)
    # the compensation's ceiling: 60000 (cflib's manual setpoint) gives 65535·volts(54.9 g)/4.2
    room = approach_headroom("rates", [named.model], [e])[0]
    t_max = 60000.0 / 65536.0 * 60.0
    top = 65535.0 * (FW_VOLTS_A * t_max ** 2 + FW_VOLTS_B * t_max) / e.v_ref
    assert room == pytest.approx(top / need - 1.0, rel=1e-9)
    # motors 3 % stronger (trim 1.03) each need 1/1.03 of the PWM: 1.03 × the room to spare
    strong = dataclasses.replace(e, motor_trim=(1.03,) * 4)
    assert approach_headroom("rates", [named.model], [strong])[0] == pytest.approx(1.03 * (room + 1) - 1,
                                                                              rel=1e-9)
    # pure-rl: every motor to 65535, uncompensated, at the battery loaded by it and 15 s of drop
    v = e.v_rest - e.r_load * 65535 / 65536 - e.drop_per_s * 15.0
    assert approach_headroom("pure-rl", [named.model], [e], 15.0)[0] == pytest.approx(
        65535 * v / e.v_ref / need - 1.0, rel=1e-9)
    # a model too heavy for the ceiling cannot hover under rates: one line, not a training run
    heavy = dataclasses.replace(named, model=named.model.replace(mass=named.model.mass * 1.1))
    assert hover_command("rates", heavy.model, e) == math.inf
    from cfrl.rl.hover.lowlevel_population import model_hover_pwm

    with pytest.raises(ConfigError, match="cannot hover under rates"):
        model_hover_pwm("rates", heavy)


@pytest.mark.parametrize("model", [MODEL, "nanobench-cf21-fw"])
@pytest.mark.parametrize("approach", ["rates", "pure-rl"])
def test_the_hover_command_holds_the_model_in_the_air(approach: str, model: str) -> None:
    """Zero actions (the hover command) from 1 m in the air hold the calibrated model within
    5 mm for 1 s (its battery drops 3 mV in that time: < 0.1 % of thrust, well under 1 mm);
    1 % more or less command moves it more than 1 cm up or down (by hand: 1 % PWM is about
    1.3 % thrust, 0.13 m/s², 6 cm in 1 s before the battery's extra sag takes part of it).
    Air starts begin with the firmware's voltage filter settled on the loaded battery: a
    power-on 4.2 V filter would sink it 17 cm first.  ``nanobench-cf21-fw``: the 2025.12
    firmware's cubic compensation and the thrust-stand curve (its thrust grows faster with the
    voltage: the 1 % moves it further)."""
    named = load_named(model)
    env = lowlevel_preset(approach)[0]
    nom = sample(named.model, named.effects, 1, 0, Spread(), False)
    h = hover_command(approach, named.model, named.effects)
    z = {}
    for k, f in (("hold", 1.0), ("up", 1.01), ("down", 0.99)):
        res = lowlevel_population_rollout(lambda o: np.zeros((len(o), 4)), env, nom,
                                          np.array([[0.0, 0.0, 1.0]]), 100, hover_pwm=h * f)
        z[k] = float(res[0].pos[-1, 2])
    assert abs(z["hold"] - 1.0) < 0.005
    assert z["up"] > 1.01 and z["down"] < 0.99


def test_pure_rl_motor_commands_bypass_the_compensation() -> None:
    """crazyflie-firmware ``motors.c``: with ``motorPowerSet.enable`` = 1 ``motorsSetRatio``
    replaces the (already compensated) ratio by the parameter, so a pure-rl policy's motor
    commands reach the rotors uncompensated: they see u · V / v_ref.  The rates approach's
    commands go through the controller's power distribution and are compensated."""
    named = load_named(MODEL)
    pop = sample(named.model, named.effects, 2, 0, Spread(), False)
    u = np.full((2, 4), 50000.0)
    volts = np.array([3.6, 3.6])
    seen = {}
    for approach in ("pure-rl", "rates"):
        b = PopulationLowLevelBatch(lowlevel_preset(approach)[0], pop)
        assert b.pop.effects[0].compensation == (approach == "rates")
        b.loop.act.v_filtered = volts.copy()
        seen[approach] = b.loop.act.step(u, volts)[1]
    np.testing.assert_allclose(seen["pure-rl"], 50000.0 * 3.6 / named.effects.v_ref, rtol=1e-12)
    t = 50000.0 / 65536.0 * 60.0
    np.testing.assert_allclose(seen["rates"], 65535.0 * (FW_VOLTS_A * t * t + FW_VOLTS_B * t) / 3.6
                               * 3.6 / named.effects.v_ref, rtol=1e-12)


def test_training_flies_a_fresh_member_every_episode_and_no_own_randomisation() -> None:
    from cfrl.rl.hover.lowlevel_population import model_hover_pwm, population_simulation

    named = load_named(MODEL)
    env = lowlevel_preset("rates")[0]
    h = model_hover_pwm("rates", named)
    b = population_simulation(env, named, True, 1, h).batch(4, 1)
    first = [m.mass for m in b.pop.models]
    b.reset(np.array([True, False, True, False]))
    again = [m.mass for m in b.pop.models]
    assert again[0] != first[0] and again[2] != first[2] and again[1::2] == first[1::2]
    assert [float(np.ravel(b.phys.params.mass)[i]) for i in range(4)] == again  # the physics flies them
    # the env's own randomisation is off: the population is the randomisation
    assert (b.thrust_gain == 1.0).all() and (b.weight_n == 0.0).all() and (b.alpha == 1.0).all()
    assert b.hover_pwm == h
    # without --randomize every episode flies the model itself
    same = population_simulation(env, named, False, 1, h).batch(3, 1)
    same.reset(np.ones(3, dtype=bool))
    assert all(m == named.model for m in same.pop.models)
    assert all(e == named.effects for e in same.pop.effects)


def test_train_on_the_model_and_eval_reproduces_the_manifest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture) -> None:
    """``cfrl train hover --approach rates --config fast --model … --randomize`` end to end
    through the CLI (the preset cut to TINY, real torch PPO, real physics); ``cfrl eval hover
    --policy v1 --model … --randomize`` of the written version (its weights from the
    safetensors) flies the manifest's population numbers again, and the version's own
    evaluation reruns on the model it was trained on."""
    import cfrl.services.hover_lowlevel as service

    def tiny(approach: str, timesteps: int | None = None) -> tuple:
        env, cfg = lowlevel_preset(approach, timesteps)
        return env, cfg.replace(**TINY)

    monkeypatch.setattr(service, "lowlevel_preset", tiny)
    monkeypatch.setenv("CFRL_POLICIES", str(tmp_path))
    capsys.readouterr()
    code = run(["train", "hover", "--approach", "rates", "--config", "fast", "--model", MODEL, "--randomize",
                "--members", "3", "--seed", "2"])
    cap = capsys.readouterr()
    out = cap.out
    assert_written_and_judged(code, cap.err, tmp_path)
    assert "v1 rates" in out and f"across the population around {MODEL}" in out
    assert f"evaluation ({MODEL})" in out and "cannot hold in the air at all" in out
    m = json.loads((tmp_path / "hover" / "v1" / "manifest.json").read_text())
    named = load_named(MODEL)
    assert m["sim_model"]["name"] == MODEL and m["sim_model"]["randomize"] is True
    pe = m["population_evaluation"]
    assert pe["members"] == 3 and pe["randomized"] and pe["model"] == MODEL
    assert m["policy"]["hover_pwm"] == pytest.approx(hover_command("rates", named.model, named.effects))
    assert pe["hover_pwm"] == m["policy"]["hover_pwm"] and len(pe["members_hover_headroom"]) == 3
    assert m["evaluation"]["flown_on"] == MODEL
    assert "--model nanobench-cf21-id --randomize --members 3" in m["reproduce"]

    assert run(["eval", "hover", "--policy", "v1", "--model", MODEL, "--randomize", "--members", "3",
                "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["population"]
    for r_got, r_rec in zip(got["results"], pe["results"], strict=True):
        np.testing.assert_allclose(r_got["members_final_distance_m"], r_rec["members_final_distance_m"],
                                   rtol=0, atol=1e-9)
        assert r_got["unstable_fraction"] == r_rec["unstable_fraction"]
    assert got["cannot_hover_fraction"] == pe["cannot_hover_fraction"]

    from cfrl.services.hover_lowlevel import rerun_lowlevel_evaluation

    # plain ``eval hover`` names the model it flies, and flies it
    assert run(["eval", "hover", "--policy", "v1", "--max-steps", "30", "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain["flown_on"] == MODEL
    assert plain["episodes"][0]["final_distance_m"] == pytest.approx(
        m["evaluation"]["origin"]["final_distance_m"], abs=1e-9)
    again = rerun_lowlevel_evaluation("v1", tmp_path)
    assert again["flown_on"] == MODEL
    for k in ("origin", "report_unseen"):
        assert again[k]["final_distance_m"] == pytest.approx(m["evaluation"][k]["final_distance_m"], abs=1e-9)


@pytest.mark.parametrize("approach", ["rates", "pure-rl"])
def test_each_member_centred_on_its_own_hover_holds_where_the_nominal_centre_does_not(approach: str) -> None:
    """A policy centred on the hover command its drone measures after take-off: with
    ``member_hover`` every member's zero action is that member's own hover command (solved
    member by member, independently of the batch), so zero actions hold every member of a
    randomised population within 1 cm for 1 s; centred on the nominal's, the heavier and
    weaker members sink and the lighter ones climb (their thrust is off by up to ~8 %).  The
    members' motor trims are not spread here: a trimmed motor tilts a drone that flies no
    correction, which no centre of the collective command can hold."""
    from cfrl.rl.hover.lowlevel_population import PopulationLowLevelBatch, flown_effects
    from cfrl.sim.trim import hover_command as one_hover

    named = load_named("nanobench-cf21-fwcal")
    env = lowlevel_preset(approach)[0]
    pop = sample(named.model, named.effects, 12, 3, Spread(trim=0.0), True)
    ceiling = 60000.0 if approach == "rates" else 65535.0
    batch = PopulationLowLevelBatch(env, pop, member_hover=True)
    want = [min(one_hover(m, flown_effects(approach, e), ceiling), ceiling)
            for m, e in zip(pop.models, pop.effects, strict=True)]
    assert batch.hover_col()[:, 0] == pytest.approx(want, rel=1e-9)
    starts = np.array([[0.0, 0.0, 1.0]])
    still = lambda o: np.zeros((len(o), 4))  # noqa: E731
    own = lowlevel_population_rollout(still, env, pop, starts, 100, hover_pwm=want[0], member_hover=True)
    nom = lowlevel_population_rollout(still, env, pop, starts, 100, hover_pwm=want[0])
    dz_own = np.array([r.pos[-1, 2] - 1.0 for r in own])
    dz_nom = np.array([r.pos[-1, 2] - 1.0 for r in nom])
    hovers = np.isfinite([one_hover(m, flown_effects(approach, e), ceiling)
                          for m, e in zip(pop.models, pop.effects, strict=True)])
    assert np.all(np.abs(dz_own[hovers]) < 0.01), dz_own
    assert np.max(np.abs(dz_nom)) > 0.03, dz_nom


def test_the_rates_thrust_action_spans_the_headroom_above_hover() -> None:
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy

    env = lowlevel_preset("rates")[0].replace(thrust_headroom=0.05)
    assert env.up_span() == 0.05 and lowlevel_preset("rates")[0].up_span() == env.thrust_span
    assert "thrust_headroom" not in lowlevel_preset("rates")[0].to_dict()
    pol = LowLevelPolicy(name="t", path=None, env=env, net=None, hover_pwm=50000.0,  # type: ignore[arg-type]
                         weights_sha256="", manifest={})
    assert pol.rate_command(np.array([1.0, 0, 0, 0]))[0] == pytest.approx(52500.0)
    assert pol.rate_command(np.array([-1.0, 0, 0, 0]))[0] == pytest.approx(50000.0 * (1 - env.thrust_span))
    assert pol.rate_command(np.array([0.0, 0, 0, 0]))[0] == pytest.approx(50000.0)
