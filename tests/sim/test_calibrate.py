"""Fast-path replay of real setpoints, named models, and calibration on a shared flight."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cfrl.errors import ArtifactError, ConfigError
from cfrl.model import DEFAULT_MODEL
from cfrl.realdata import head, load_flight, shared_flight
from cfrl.services.realdata_gap import sim_to_real_gap
from cfrl.sim.aero import AeroOptions
from cfrl.sim.calibrate import PARAMS, fit, model_for, path_rms_3d
from cfrl.sim.models import SHIPPED_DIR, list_models, load_model, load_named, save_model
from cfrl.sim.replay import replay_flight, sim_origin


@pytest.fixture(scope="module")
def takeoff():
    """The circle's first 5 s: idle, take-off to 1 m and its overshoot."""
    return head(load_flight(shared_flight("circle")), 5.0)


def test_replay_starts_where_the_real_drone_stood(takeoff):
    tr = replay_flight(takeoff, [DEFAULT_MODEL]).single()
    first, _ = takeoff.setpoint.window
    # at rest on the floor, in the flight's frame: the translation puts it at the Vicon rest point
    assert np.allclose(tr.pos[:first], takeoff.rest_position(), atol=1e-9)
    floor = takeoff.rest_position()[2] - DEFAULT_MODEL.collision_half_height
    assert sim_origin(takeoff)[2] == pytest.approx(floor)
    assert np.all(tr.pwm[:first] == 0.0)
    # it takes off and follows the setpoints to about 1 m
    k = np.searchsorted(takeoff.t, 4.8)
    assert tr.pos[k, 2] == pytest.approx(1.0, abs=0.15)
    assert tr.meta["controller"] == "pid"


def test_mellinger_replay_holds_the_recorded_setpoint(takeoff):
    tr = replay_flight(takeoff, [DEFAULT_MODEL], controller="mellinger").single()
    assert tr.meta["controller"] == "mellinger"
    # 0.5 s after the recorded take-off ramp has reached its 1 m setpoint (and before the
    # recording's setpoint jumps in x–y at 4.8 s): the Mellinger holds x and y on a constant
    # setpoint as on the hover test (no horizontal force to fight: sub-millimetre).  In z the
    # integrator, charged while the drone lagged the 0.7 m/s ramp, carries it past the
    # setpoint: above it, never below (measured 1.4 cm; bound 3 cm, against the 11 cm the
    # real drone's PID overshoots there)
    k = int(np.searchsorted(takeoff.t, 4.5))
    sp = takeoff.setpoint.pos[k]
    assert sp[2] == pytest.approx(1.0, abs=1e-3)
    assert np.abs(tr.pos[k, :2] - sp[:2]).max() < 1e-3
    assert 0.0 < tr.pos[k, 2] - sp[2] < 0.03


def test_calibration_reduces_the_gap_on_the_flight_it_fits(takeoff):
    res = fit([takeoff], params=("thrust_map_scale",), rounds=2, points=4)
    before, after = res.before.objective_m, res.best.objective_m
    # the default model hovers at ~38 700 PWM where this drone needs ~55 000: a weaker thrust map
    assert 0.6 < res.values["thrust_map_scale"] < 0.9
    assert after < 0.6 * before
    assert res.best in res.history and len(res.history) >= 4
    # the objective is what the gap calls the path RMS difference
    g = sim_to_real_gap(takeoff.t, takeoff.truth.pos, res.best_traces[0].pos, takeoff.setpoint.pos,
                        takeoff.setpoint.active)
    assert g.path_rms_3d_m == pytest.approx(after)
    assert g.path_rms_m["z"] < 0.5 * sim_to_real_gap(
        takeoff.t, takeoff.truth.pos, res.before_traces[0].pos, takeoff.setpoint.pos,
        takeoff.setpoint.active).path_rms_m["z"]


def test_fit_refuses_bad_requests(takeoff):
    with pytest.raises(ConfigError, match="unknown calibration parameter"):
        fit([takeoff], params=("mass",))
    with pytest.raises(ConfigError, match="named once"):
        fit([takeoff], params=("drag_scale", "drag_scale"))
    with pytest.raises(ConfigError, match="rounds"):
        fit([takeoff], rounds=0)
    with pytest.raises(ConfigError, match="points >= 4"):
        fit([takeoff], points=3)


def test_parameters_set_the_model():
    m = model_for({"thrust_map_scale": 0.75, "drag_scale": 0.5, "motor_tau": 0.03})
    assert m.pwm2rpm_scale == pytest.approx(0.75 * DEFAULT_MODEL.pwm2rpm_scale)
    assert m.pwm2rpm_const == pytest.approx(0.75 * DEFAULT_MODEL.pwm2rpm_const)
    assert m.drag_xy == pytest.approx(0.5 * DEFAULT_MODEL.drag_xy) and m.motor_tau == 0.03
    # the thrust-to-weight ratio follows the map: full PWM gives the model's maximum rotor speed
    full = 4 * m.kf * (m.pwm2rpm_scale * 65535 + m.pwm2rpm_const) ** 2 / (m.mass * 9.81)
    assert m.thrust2weight == pytest.approx(full, rel=0.01)
    assert m.max_rpm == pytest.approx(m.pwm2rpm_scale * 65535 + m.pwm2rpm_const, rel=0.01)
    assert set(PARAMS) == {"thrust_map_scale", "drag_scale", "motor_tau", "drag_k", "thrust_curve_k"}


def test_named_models_round_trip(tmp_policies):
    # the built-in model, then the shipped ones (found from any working directory)
    shipped = sorted(p.stem for p in SHIPPED_DIR.glob("*.json"))
    assert "nanobench-cf21" in shipped
    assert list_models() == ["cf2x", *shipped] and load_model("cf2x") is DEFAULT_MODEL
    m = model_for({"thrust_map_scale": 0.75})
    path = save_model("cf21-test", m, AeroOptions(drag=True), {"fitted": {"thrust_map_scale": 0.75}})
    assert path == tmp_policies / "models" / "cf21-test.json"
    named = load_named("cf21-test")
    assert named.model == m.replace(name="cf21-test") and named.aero.drag
    assert named.info["fitted"] == {"thrust_map_scale": 0.75}
    assert list_models() == ["cf2x", *sorted(["cf21-test", *shipped])]
    with pytest.raises(ConfigError, match="--force"):
        save_model("cf21-test", m, AeroOptions(), {})
    save_model("cf21-test", m, AeroOptions(drag=True), {"fitted": {"thrust_map_scale": 0.75}}, force=True)
    doc = json.loads(path.read_text())
    doc["model"]["mass"] = 0.05
    path.write_text(json.dumps(doc))
    with pytest.raises(ArtifactError, match="sha256"):
        load_model("cf21-test")
    with pytest.raises(ConfigError, match="unknown model"):
        load_model("nope")
    with pytest.raises(ConfigError, match="built-in"):
        save_model("cf2x", m, AeroOptions(), {})
    with pytest.raises(ConfigError, match="model name"):
        save_model("Bad Name", m, AeroOptions(), {})


def test_objective_is_the_3d_path_rms_of_each_candidate():
    real = np.zeros((4, 3))
    sims = np.zeros((4, 2, 3))
    sims[:, 0, 0] = 0.3  # 0.3 m off in x throughout
    sims[:, 1, 2] = [0.0, 0.4, 0.0, 0.4]  # 0.4 m off in z half the time
    mask = np.array([True, True, True, True])
    assert np.allclose(path_rms_3d(real, sims, mask), [0.3, 0.4 / np.sqrt(2)])
    assert np.allclose(path_rms_3d(real, sims, np.array([True, False, True, False])), [0.3, 0.0])
    with pytest.raises(ConfigError):
        path_rms_3d(real, sims[:, 0], mask)


@pytest.mark.parametrize("controller", ["pid", "mellinger"])
def test_a_round_of_candidates_flies_as_one_batch_each_as_alone(takeoff, controller):
    """A calibration round flies its candidate models as one batch of the kernel (per-drone
    model constants; the PID compiled for the batch as the Mellinger is).  Each row is its own
    drone: the batch flies each candidate as a batch of one of that model flies it, to the
    kernel's 1e-12 m (the same operations on the same numbers)."""
    from cfrl.sim.calibrate import FITTED_AERO, fly_models, target

    tg = target(takeoff)
    cands = [model_for({"thrust_map_scale": s, "drag_scale": d})
             for s, d in ((0.7, 0.0), (0.8, 1.5), (1.0, 3.0))]
    both = fly_models(tg, cands, controller, aero=FITTED_AERO)
    for j, m in enumerate(cands):
        alone = fly_models(tg, [m], controller, aero=FITTED_AERO)
        np.testing.assert_allclose(both.pos[:, j], alone.pos[:, 0], rtol=0.0, atol=1e-12)
        np.testing.assert_array_equal(both.pwm[:, j], alone.pwm[:, 0])
    # and the candidates differ: the weak thrust map climbs later than the strong one
    k = int(np.searchsorted(takeoff.t, 4.0))
    assert both.pos[k, 0, 2] < both.pos[k, 2, 2] - 0.05


def test_a_replays_controller_holds_its_estimate_on_the_setpoints(takeoff):
    # an estimate 2 cm off along y for the whole flight: the Mellinger holds the estimate on
    # the hover setpoint, so the simulated drone sits 2 cm the other way (x untouched)
    from cfrl.sim.replay import replay_setpoints

    org = sim_origin(takeoff)
    err = np.zeros((len(takeoff.t), 3))
    err[:, 1] = 0.02
    plain, off = (replay_setpoints(takeoff.setpoint, [DEFAULT_MODEL], org, takeoff.initial_yaw(),
                                   "mellinger", pos_error=e).single() for e in (None, err))
    k = int(np.searchsorted(takeoff.t, 4.5))
    assert off.pos[k, 1] - plain.pos[k, 1] == pytest.approx(-0.02, abs=2e-3)
    assert off.pos[k, 0] == pytest.approx(plain.pos[k, 0], abs=1e-3)


def test_a_replay_can_fly_the_flights_own_estimate_error(takeoff, capsys):
    # --estimate-error: the logged estimate less the Vicon truth, added to what the simulated
    # controller sees (the link path hands it to the simulated Crazyflie as a track file)
    from cfrl.cli.main import run
    from cfrl.realdata.estimate_error import logged_estimate_error

    e = logged_estimate_error(takeoff)
    assert np.allclose(e.pos, np.nan_to_num(takeoff.estimate.pos - takeoff.truth.pos))
    assert np.allclose(e.vel, np.nan_to_num(takeoff.estimate.vel - takeoff.truth.vel))
    plain = replay_flight(takeoff, [DEFAULT_MODEL]).single()
    seen = replay_flight(takeoff, [DEFAULT_MODEL], estimate_error=True).single()
    assert not np.allclose(plain.pos, seen.pos)
    # a flight whose only position is its own estimate has no error to fly
    import dataclasses

    from cfrl.errors import ConfigError

    with pytest.raises(ConfigError, match="motion-capture"):
        logged_estimate_error(dataclasses.replace(takeoff, truth_source="estimate"))
    capsys.readouterr()
    assert run(["sim", "replay", str(shared_flight("circle")), "--seconds", "5", "--fast",
                "--estimate-error", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["estimate_error"] is True
    assert s["estimate_mount_offset_deg"] == pytest.approx(e.mount_deg(), abs=1e-3)
    assert run(["sim", "replay", str(shared_flight("circle")), "--seconds", "5", "--fast",
                "--estimate-error"]) == 0
    # (whitespace folded: the console wraps to its width)
    assert "attitude mount offset removed: roll" in " ".join(capsys.readouterr().out.split())
    # without the option, a flight that could fly its estimate error says so
    assert run(["sim", "replay", str(shared_flight("circle")), "--seconds", "5", "--fast"]) == 0
    assert "--estimate-error has the simulated controller see" in " ".join(capsys.readouterr().out.split())


def test_a_calibration_with_the_estimate_error_judges_what_such_a_replay_flies(takeoff):
    # sim calibrate --estimate-error: every candidate flies the flight's own estimate error,
    # so the fitted model's objective is the gap of exactly that replay
    res = fit([takeoff], params=("thrust_map_scale",), rounds=1, points=4, estimate_error=True)
    again = replay_flight(takeoff, [res.model], aero=res.aero, estimate_error=True).single()
    g = sim_to_real_gap(takeoff.t, takeoff.truth.pos, again.pos, takeoff.setpoint.pos,
                        takeoff.setpoint.active)
    assert g.path_rms_3d_m == pytest.approx(res.best.objective_m, rel=1e-9)
    plain = fit([takeoff], params=("thrust_map_scale",), rounds=1, points=4)
    assert plain.best.objective_m != pytest.approx(res.best.objective_m, rel=1e-6)
