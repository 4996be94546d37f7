import json

from cfrl.cli.main import run


def test_sim_fly_helix_json(capsys):
    assert run(["sim", "fly", "helix", "--backend", "numpy", "--duration", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["rmse_m"]) == {"x", "y", "z"} and out["gains"] == "firmware"
    assert "max_error_m" in out


def test_sim_step_json(capsys):
    assert run(["sim", "step", "--axis", "z", "--size", "0.3", "--backend", "numpy", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rise_time_s", "settling_time_s", "overshoot", "peak"):
        assert key in out


def test_bad_gain_file_is_one_clear_line_and_nonzero(tmp_path, capsys):
    bad = tmp_path / "g.json"
    bad.write_text('{"ctrlMel.kp_xy": NaN}')
    assert run(["sim", "fly", "helix", "--gains", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ctrlMel.kp_xy is nan; allowed range [0, 5]" in err[0]


def test_version_and_help(capsys):
    assert run(["--version"]) == 0
    assert "cfrl" in capsys.readouterr().out
    assert run(["sim", "fly", "helix", "--help"]) == 0
    assert "Example" in capsys.readouterr().out


def test_sim_helix_log_is_a_flight_log_that_compare_reads(tmp_path, capsys):
    a, b = tmp_path / "default.mcap", tmp_path / "detuned.mcap"
    assert run(["sim", "fly", "helix", "--backend", "numpy", "--duration", "4", "--log", str(a)]) == 0
    bad = tmp_path / "detuned.json"
    bad.write_text(json.dumps({"ctrlMel.kp_xy": 0.15, "ctrlMel.kd_xy": 0.05}))
    assert run(["sim", "fly", "helix", "--backend", "numpy", "--duration", "4", "--gains", str(bad),
                "--log", str(b)]) == 0
    capsys.readouterr()
    assert run(["compare-logs", str(b), str(a), "--json"]) == 0
    logs = {entry["path"]: entry for entry in json.loads(capsys.readouterr().out)["logs"]}
    assert logs[str(a)]["rank"] == 1 and logs[str(b)]["rank"] == 2
    assert logs[str(a)]["command"] == "sim fly helix"


def test_model_option_selects_a_calibrated_model(tmp_path, monkeypatch, capsys):
    from cfrl.model import DEFAULT_MODEL
    from cfrl.sim.aero import AeroOptions
    from cfrl.sim.models import save_model

    monkeypatch.setenv("CFRL_POLICIES", str(tmp_path))
    save_model("weak", DEFAULT_MODEL.replace(pwm2rpm_scale=0.2685 * 0.9), AeroOptions(), {})
    assert run(["sim", "step", "--backend", "numpy", "--model", "weak", "--json"]) == 0
    weak = json.loads(capsys.readouterr().out)
    assert run(["sim", "step", "--backend", "numpy", "--json"]) == 0
    base = json.loads(capsys.readouterr().out)
    assert weak["model"] == "weak" and base["model"] == "cf2x"
    assert weak["rise_time_s"] != base["rise_time_s"]
    assert run(["sim", "step", "--model", "nope"]) == 2
