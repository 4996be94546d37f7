"""Gain sets across a population around a calibrated model: gains check and tune --randomize."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.model import DEFAULT_MODEL
from cfrl.rl.common import artifact
from cfrl.rl.common.td3 import TD3Config
from cfrl.rl.tune.config import EvalConfig, TuneConfig, TuneEnvConfig
from cfrl.services.population import evaluate
from cfrl.services.tune import tune_sim
from cfrl.sim.aero import AeroOptions
from cfrl.sim.effects import Effects
from cfrl.sim.models import save_model
from cfrl.sim.population import sample
from cfrl.sim.population_helix import fly_helix

# a few short flights: every stage of the job, nothing tuned (as tests/services/test_tune.py)
TINY = TuneConfig(name="tiny", env=TuneEnvConfig(defaults="firmware", flight_s=0.4),
                  td3=TD3Config(timesteps=8, n_envs=4, learning_starts=4, batch_size=8),
                  eval=EvalConfig(helix_duration=2.0, step_settle_s=0.5, step_duration_s=2.0), why="test")


@pytest.fixture
def weak(tmp_policies):
    """A model with the identified effects on (battery, compensation, drag)."""
    m = DEFAULT_MODEL.replace(pwm2rpm_scale=0.2685 * 0.95, pwm2rpm_const=4070.3 * 0.95,
                              thrust2weight=2.25 * 0.95**2)
    save_model("weak-fx", m, AeroOptions(), {}, effects=Effects(battery=True, compensation=True, drag_k=0.4))
    return "weak-fx"


def test_a_set_against_itself_beats_nothing(weak):
    r = evaluate(FIRMWARE_DEFAULTS, "firmware", weak, n=6, seed=1)
    # the same set on the same drones: identical flights, so never strictly better
    assert r["beats_defaults_fraction"] == 0.0 and not r["better_than_defaults"]
    assert r["set"] == r["defaults"] and r["members"] == 6
    assert r["set"]["unstable_fraction"] == 0.0 and 0.0 < r["set"]["median_rmse_3d_m"] < 0.1


def test_an_unflyable_member_is_unstable():
    pop = sample(DEFAULT_MODEL, Effects(), 2, randomize=False)
    heavy = pop.models[1].replace(mass=0.08)  # three times the weight: it cannot climb
    pop.models[1] = heavy
    rmse, unstable = fly_helix(pop, [FIRMWARE_DEFAULTS] * 2)
    assert list(unstable) == [False, True] and np.isfinite(rmse[0])


def test_gains_check_cli(weak, capsys):
    assert run(["gains", "check", "report-tuned", "--model", weak, "--members", "4", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["model"] == weak and s["members"] == 4
    # the command reports the population job's own figures: the same four members flown again
    # give the same fractions and RMSEs, and a fraction of four members is a multiple of 1/4
    from cfrl.services.population import check_gains

    direct = check_gains("report-tuned", weak, n=4)
    assert s["beats_defaults_fraction"] == direct["beats_defaults_fraction"]
    assert s["set"] == direct["set"] and s["defaults"] == direct["defaults"]
    assert (4 * s["beats_defaults_fraction"]).is_integer()
    assert run(["gains", "check", "report-tuned", "--model", "nope"]) == 2


@pytest.mark.slow
def test_tune_with_model_and_randomize_records_the_population(weak, tmp_policies):
    out = tune_sim(TINY, seed=2, model=weak, randomize=True, population=4)
    man = json.loads((out.path / artifact.MANIFEST).read_text())
    assert man["model"] == weak and man["randomize"] is True
    p = man["population"]
    assert p["members"] == 4 and p["model"] == weak and p["gains_sha256"] == man["gains_sha256"]
    assert out.summary["population"]["beats_defaults_fraction"] == p["beats_defaults_fraction"]


@pytest.mark.parametrize("version, model", [("v2", "nanobench-cf21-id"), ("v3", "nanobench-cf21-fwcal")])
def test_the_shipped_randomized_set_beats_the_defaults_as_its_manifest_says(version, model):
    # policies/gains/v2 and v3 (cfrl tune --sim --model MODEL --randomize --seed 0): the
    # manifest's population evaluation is what the set flies today, and it clears the bar
    from pathlib import Path

    from cfrl.services.population import BEATS_TARGET, check_gains

    folder = Path(__file__).resolve().parents[2] / "policies" / "gains" / version
    man = json.loads((folder / artifact.MANIFEST).read_text())
    assert man["model"] == model and man["randomize"] is True
    rec = man["population"]
    now = check_gains(str(folder), rec["model"], rec["members"], rec["seed"])
    assert now["gains_sha256"] == man["gains_sha256"] and now["redrawn"] == rec["redrawn"]
    for key in ("set", "defaults"):
        for stat, v in rec[key].items():
            assert now[key][stat] == pytest.approx(v, rel=1e-9, abs=1e-12)
    assert now["beats_defaults_fraction"] == rec["beats_defaults_fraction"] >= BEATS_TARGET
    assert now["better_than_defaults"] and rec["members"] == 100


def test_the_helix_test_flies_the_estimate_errors_it_is_given():
    # two copies of one drone; the second's controller sees its position 2 cm further along x.
    # The Mellinger acts on position errors only and its integrators hold the estimate on the
    # reference, so once settled the second drone flies the first's path shifted by −2 cm
    from cfrl.control.setpoint import Setpoint
    from cfrl.sim.kernel import ClosedLoop
    from cfrl.sim.population import run as run_population
    from cfrl.sim.state import hover_state

    pop = sample(DEFAULT_MODEL, Effects(), 2, randomize=False)
    d = np.array([0.02, 0.0, 0.0])
    seen: list[tuple[int, float]] = []

    def errors(steps: int, dt: float):
        seen.append((steps, dt))
        pe = np.zeros((steps, 2, 3))
        pe[:, 1] = d
        return pe, np.zeros((steps, 2, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (steps, 2, 1))

    plain, _ = fly_helix(pop, [FIRMWARE_DEFAULTS] * 2)
    off, unstable = fly_helix(pop, [FIRMWARE_DEFAULTS] * 2, errors=errors)
    assert seen and seen[0][1] == pytest.approx(0.001) and not unstable.any()
    assert off[0] == pytest.approx(plain[0], rel=1e-12) and plain[0] == pytest.approx(plain[1], rel=1e-12)
    assert abs(off[1] - plain[0]) > 1e-3  # the second drone flew its error
    # the same loop, hovering, the second drone started where its error puts it: its whole
    # path is the first's shifted by the error (to rounding)
    loop = ClosedLoop(2, "mellinger", [FIRMWARE_DEFAULTS] * 2, pop.models, ticks_per_step=1)
    st = hover_state(np.array([0.0, 0.0, 0.5]), pop.models[0], 2)
    st.pos[1] -= d
    loop.set_state(st)
    steps = 8000
    pe, ve, ae = errors(steps, loop.dt)
    rec = run_population(loop, steps, lambda k: Setpoint(pos=np.array([0.0, 0.0, 0.5])), pop.effects,
                         pop.models, pos_error=pe, vel_error=ve, att_error=ae)
    loop.close()
    assert np.allclose(rec.pos[:, 1] - rec.pos[:, 0], -d, atol=1e-9)
    assert np.ptp(rec.pos[:, 0, 0]) < 1e-6  # and the first did not move sideways


def test_gains_check_can_fly_the_real_flights_own_estimate_errors(capsys):
    # --real-errors: member i flies shared flight i mod 5's logged error (member 0 none), the
    # same for both sets, so the nominal member's figures are those of the drawn population
    args = ["gains", "check", "v3", "--model", "nanobench-cf21-fwcal", "--members", "6", "--json"]
    assert run(args) == 0
    drawn = json.loads(capsys.readouterr().out)
    assert run(args + ["--real-errors"]) == 0
    real = json.loads(capsys.readouterr().out)
    assert real["estimate_errors"] == "real flights" and "estimate_errors" not in drawn
    assert [o["flight"] for o in real["errors_from"]] == ["helix", "circle_fast", "helix_fast", "trefoil",
                                                          "circle"]
    assert real["nominal"] == drawn["nominal"]
    assert real["set"]["median_rmse_3d_m"] != pytest.approx(drawn["set"]["median_rmse_3d_m"], rel=1e-3)
    assert run(args[:-1] + ["--real-errors"]) == 0
    assert "real flight's own logged estimate error" in " ".join(capsys.readouterr().out.split())
